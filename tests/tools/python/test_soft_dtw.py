"""nemf_tools.soft_dtw: the PyTorch soft-DTW reference against a brute force over all alignments, and the
committed golden of the C++ tests against what the command writes."""

import itertools
import math
import subprocess
import tempfile
import unittest
from pathlib import Path

import torch

import tool_runner

from nemf_tools import soft_dtw as sd

REPO = tool_runner.REPO


def alignments(n, m):
    """Every monotone path from (0, 0) to (n-1, m-1) with steps (1,0), (0,1), (1,1)."""
    def walk(i, j):
        if (i, j) == (n - 1, m - 1):
            yield [(i, j)]
            return
        for di, dj in ((1, 0), (0, 1), (1, 1)):
            if i + di < n and j + dj < m:
                for rest in walk(i + di, j + dj):
                    yield [(i, j)] + rest
    return list(walk(0, 0))


class SoftDtwReferenceTest(unittest.TestCase):
    def test_recursion_is_the_soft_minimum_over_all_alignments(self):
        g = torch.Generator().manual_seed(1)
        for n, m, gamma in ((3, 4, 0.1), (4, 4, 1.0), (2, 5, 0.5)):
            x = torch.randn(n, 2, generator=g, dtype=torch.float64)
            y = torch.randn(m, 2, generator=g, dtype=torch.float64)
            D = ((x[:, None] - y[None]) ** 2).sum(-1)
            costs = torch.stack([sum(D[i, j] for i, j in path) for path in alignments(n, m)])
            brute = -gamma * torch.logsumexp(-costs / gamma, 0)
            self.assertAlmostEqual(sd.soft_dtw(x, y, gamma).item(), brute.item(), places=12)

    def test_divergence_of_a_sequence_with_itself_is_zero(self):
        x = torch.randn(6, 3, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
        self.assertEqual(sd.divergence(x, x, 0.1).item(), 0.0)

    def test_committed_golden_is_what_the_command_writes(self):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "soft_dtw.golden"
            subprocess.run(tool_runner.command("soft_dtw") + ["-o", str(out)], check=True)
            written = out.read_text().split("\n")
        committed = (REPO / "tests" / "fixtures" / "soft_dtw.golden").read_text().split("\n")
        self.assertEqual(len(written), len(committed))
        for a, b in zip(written, committed):
            va, vb = a.split(), b.split()
            self.assertEqual(len(va), len(vb))
            for p, q in zip(va, vb):
                if p == q:
                    continue
                self.assertTrue(math.isclose(float(p), float(q), rel_tol=1e-12, abs_tol=1e-15), (p, q))


if __name__ == "__main__":
    unittest.main()
