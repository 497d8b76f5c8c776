"""Test-session setup shared by every test folder.

Several tests play a user's Ctrl-C (SIGINT to armcal, in this process or a child) and assert
that the arm is stopped and the session closed. A non-interactive shell starts background jobs
(``cmd &``) with SIGINT ignored, and Python then never raises KeyboardInterrupt; children inherit
the ignored signal. Restore Python's own handler here, so those tests see what a user at a
terminal sees however the suite was started (children then start with the default action).
"""

from __future__ import annotations

import signal

if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
