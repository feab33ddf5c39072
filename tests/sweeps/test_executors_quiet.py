"""A sweep that stops its workers keeps the pool's manager thread quiet about a future it cancelled
(CPython 3.11's InvalidStateError), and nothing else: any other exception in a thread is still reported."""

import concurrent.futures as cf
import threading

from qsim.sweeps import executors


def _raise_in_thread(exc: BaseException) -> None:
    def boom():
        raise exc

    t = threading.Thread(target=boom)
    t.start()
    t.join()


def test_only_invalid_state_is_silenced(monkeypatch):
    seen = []
    monkeypatch.setattr(threading, "excepthook", lambda args: seen.append(args.exc_type))
    executors._quiet_broken_pool()
    executors._quiet_broken_pool()  # (once is enough: not wrapped twice)
    _raise_in_thread(cf.InvalidStateError("CANCELLED: <Future state=cancelled>"))
    _raise_in_thread(ValueError("a real error"))
    assert seen == [ValueError]
