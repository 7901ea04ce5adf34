"""Progress bars: on a terminal only, never in logs, pipes or CI."""

import io
import sys
import unittest
from unittest import mock

from diagrams.progress import progress


class _Terminal(io.StringIO):
    def isatty(self):
        return True


class TestProgress(unittest.TestCase):
    def test_silent_when_stderr_is_not_a_terminal(self):
        with mock.patch.object(sys, "stderr", io.StringIO()) as err:
            with progress(3, "task") as bar:
                bar.update(3)
                self.assertTrue(bar.disable)
            self.assertEqual(err.getvalue(), "")

    def test_shown_with_a_count_on_a_terminal(self):
        with mock.patch.object(sys, "stderr", _Terminal()) as err:
            with progress(3, "task", desc="bench") as bar:
                bar.update(3)
                self.assertFalse(bar.disable)
            self.assertIn("bench:", err.getvalue())
            self.assertIn("/3", err.getvalue())

    def test_off_when_asked(self):
        with mock.patch.object(sys, "stderr", _Terminal()) as err:
            with progress(3, "task", enabled=False) as bar:
                bar.update(3)
            self.assertEqual(err.getvalue(), "")
