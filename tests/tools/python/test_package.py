"""The nemf_tools package as a package: every module imports alone in a fresh interpreter, the modules'
imports of one another (at the top or inside functions) form no cycle, every command module answers --help
through ``python3 -m``, and no Python file under tools/ or tests/ edits ``sys.path``."""

import ast
import re
import subprocess
import unittest
from pathlib import Path

import tool_runner

PACKAGE = Path(tool_runner.PACKAGE_ROOT) / "nemf_tools"
MODULES = sorted(p.stem for p in PACKAGE.glob("*.py") if p.stem not in ("__init__", "__main__"))
COMMANDS = ("blob", "blob_to_c", "calibrate", "convert", "direct", "encoder_golden", "export_onnx", "fit", "fixed", "golden",
            "latent", "maps", "motion", "plot", "prior", "quantize", "renavigate", "rotation_errors", "soft_dtw", "strip", "summary", "train")


def package_imports(path):
    """The nemf_tools modules that the module at ``path`` imports anywhere in its body."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1 and node.module is None:          # from . import a, b
                found.update(a.name for a in node.names)
            elif node.level == 1:                                 # from .a import x
                found.add(node.module.split(".")[0])
            elif node.module == "nemf_tools":                     # from nemf_tools import a
                found.update(a.name for a in node.names)
            elif node.module and node.module.startswith("nemf_tools."):
                found.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            found.update(a.name.split(".")[1] for a in node.names if a.name.startswith("nemf_tools."))
    return found


def find_cycle(graph):
    """A list [a, b, ..., a] of modules that import one another in a ring, or None."""
    state = {}

    def visit(name, trail):
        if state.get(name) == "open":
            return trail[trail.index(name):] + [name]
        if state.get(name) == "done":
            return None
        state[name] = "open"
        for dep in sorted(graph[name]):
            cycle = visit(dep, trail + [name])
            if cycle:
                return cycle
        state[name] = "done"
        return None
    for name in sorted(graph):
        cycle = visit(name, [])
        if cycle:
            return cycle
    return None


class PackageTest(unittest.TestCase):
    def test_the_package_has_the_modules_the_commands_name(self):
        self.assertEqual(sorted(set(COMMANDS) - set(MODULES)), [])
        from nemf_tools import __main__ as dispatcher
        self.assertEqual(tuple(sorted(dispatcher.COMMANDS)), tuple(sorted(COMMANDS)))

    def test_every_library_module_imports_alone_in_a_fresh_interpreter(self):
        # (the command modules are imported alone by test_every_command_answers_help)
        for name in sorted(set(MODULES) - set(COMMANDS)):
            with self.subTest(module=name):
                r = subprocess.run([tool_runner.PYTHON, "-c", "import nemf_tools.%s" % name],
                                   capture_output=True, text=True, timeout=300, cwd="/")
                self.assertEqual(r.returncode, 0, r.stderr[-2000:])

    def test_no_import_cycle(self):
        graph = {name: package_imports(PACKAGE / (name + ".py")) for name in MODULES}
        for name, deps in graph.items():
            self.assertEqual(sorted(deps - set(MODULES)), [], "%s imports a module the package lacks" % name)
        self.assertIn("blob", graph["quantize"])
        self.assertEqual(find_cycle(graph), None)

    def test_the_cycle_check_sees_cycles(self):
        self.assertEqual(find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}), ["a", "b", "c", "a"])
        self.assertEqual(find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}), None)
        import tempfile
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "m.py"
            p.write_text("from . import blob as nb\n\ndef f():\n    from nemf_tools import quantize\n"
                         "    import nemf_tools.fixed\n    from .calibrate import x\n")
            self.assertEqual(package_imports(p), {"blob", "quantize", "fixed", "calibrate"})

    def test_every_command_answers_help(self):
        for name in COMMANDS:
            with self.subTest(command=name):
                r = subprocess.run(tool_runner.command(name) + ["--help"], capture_output=True, text=True,
                                   timeout=300, cwd="/")
                self.assertEqual(r.returncode, 0, r.stderr[-2000:])
                self.assertIn("usage", r.stdout.lower())
        r = subprocess.run([tool_runner.PYTHON, "-m", "nemf_tools", "summary", "--help"], capture_output=True,
                           text=True, timeout=120, cwd="/")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("nemf_tools.summary", r.stdout)
        r = subprocess.run([tool_runner.PYTHON, "-m", "nemf_tools", "no_such_command"], capture_output=True,
                           text=True, timeout=120, cwd="/")
        self.assertEqual(r.returncode, 2)

    def test_no_python_file_edits_sys_path(self):
        pattern = re.compile(r"\bsys\s*\.\s*path\s*(\.\s*(insert|append|extend|remove)\b|\[|\s*[+]?=)")
        roots = [tool_runner.REPO / "tools", tool_runner.REPO / "tests", tool_runner.REPO / "benchmarks"]
        files = [p for root in roots for p in root.rglob("*.py")]
        self.assertIn(Path(__file__).resolve(), [p.resolve() for p in files])
        offenders = ["%s:%d" % (p.relative_to(tool_runner.REPO), i + 1)
                     for p in files if p.resolve() != Path(__file__).resolve()
                     for i, line in enumerate(p.read_text(errors="replace").splitlines()) if pattern.search(line)]
        self.assertEqual(offenders, [])
        for line in ("sys.path.insert(0, here)", "sys.path.append(x)", "sys.path[:0] = [x]", "sys.path += [x]"):
            self.assertTrue(pattern.search(line), line)
        self.assertFalse(pattern.search("print(sys.path)"))


if __name__ == "__main__":
    unittest.main()
