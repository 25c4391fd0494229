"""nemf_tools.blob_to_c: the firmware header holds the blob's bytes, under the names --symbol gives."""

import os
import re
import tempfile
import unittest

import tool_runner

from nemf_tools import blob_to_c

FIXTURE = tool_runner.REPO / "tests" / "fixtures" / "small_v3.nemf"


class BlobToCTest(unittest.TestCase):
    def test_header_holds_the_blob(self):
        with tempfile.TemporaryDirectory() as d:
            out = os.path.join(d, "m.h")
            self.assertEqual(blob_to_c.main([str(FIXTURE), "-o", out, "--symbol", "my_model"]), 0)
            text = open(out).read()
        data = FIXTURE.read_bytes()
        self.assertIn("alignas(64) const unsigned char my_model_data[%d] = {" % len(data), text)
        self.assertIn("const std::size_t my_model_size = %d;" % len(data), text)
        body = text.split("{", 1)[1].split("};", 1)[0]
        self.assertEqual(bytes(int(h, 16) for h in re.findall(r"0x([0-9a-f]{2})", body)), data)

    def test_refuses_a_file_that_is_not_a_blob(self):
        with tempfile.TemporaryDirectory() as d:
            bad = os.path.join(d, "bad.nemf")
            with open(bad, "wb") as f:
                f.write(b"NOPE" + bytes(60))
            self.assertEqual(blob_to_c.main([bad, "-o", os.path.join(d, "m.h")]), 2)
            self.assertFalse(os.path.exists(os.path.join(d, "m.h")))


if __name__ == "__main__":
    unittest.main()
