"""Suite-wide setup."""

import signal


def pytest_configure(config):
    # A shell's background job (`make test &`, a CI step started so) begins with SIGINT
    # ignored, and every child inherits that: the tests that press Ctrl-C on a `twin run`
    # would see it ignored.  The suite runs with Python's own Ctrl-C handling, as it has in a
    # terminal (a handler, unlike SIG_IGN, is reset to the default in an exec'd child).
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
