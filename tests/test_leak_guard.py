"""The suite's leak guard (tests/conftest.py) fails a test that leaves a child process or a bound socket behind,
and passes one that cleans up. Run on small inner test files in a separate pytest process."""

from pathlib import Path

CONFTEST = (Path(__file__).parent / "conftest.py").read_text()

INNER = '''
import socket
import subprocess
import sys

def test_leaves_a_bound_udp_socket():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    test_leaves_a_bound_udp_socket.keep = s

def test_leaves_a_child_running():
    test_leaves_a_child_running.keep = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])

def test_cleans_up_after_itself():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()

def test_an_unbound_socket_pair_is_no_leak():
    test_an_unbound_socket_pair_is_no_leak.keep = socket.socketpair()
'''


def test_the_guard_fails_tests_that_leak_and_passes_tests_that_clean_up(pytester):
    pytester.makeconftest(CONFTEST)
    pytester.makepyfile(test_inner=INNER)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=4, errors=2)
    result.stdout.fnmatch_lines([
        "*test_leaves_a_bound_udp_socket left behind: bound socket(s) still open: udp *",
        "*test_leaves_a_child_running left behind: child process(es) * still running*",
    ])
