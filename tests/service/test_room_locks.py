"""The pipeline's per-room locks: one room's writers queue; no two threads wait for each other."""

from __future__ import annotations

import threading

from service.pipeline import RoomLocks


def test_two_threads_on_one_room_take_turns() -> None:
    locks = RoomLocks()
    inside = threading.Event()
    release = threading.Event()
    entered_second = threading.Event()

    def first() -> None:
        with locks.hold(1):
            inside.set()
            release.wait(5)

    def second() -> None:
        with locks.hold(1):
            entered_second.set()

    t1 = threading.Thread(target=first)
    t1.start()
    assert inside.wait(5)
    t2 = threading.Thread(target=second)
    t2.start()
    assert not entered_second.wait(0.2)  # room 1 is held
    release.set()
    assert entered_second.wait(5)
    t1.join(5)
    t2.join(5)


def test_a_thread_holding_one_room_never_waits_for_another() -> None:
    """Each thread holds its room and asks for the other's: neither waits (no deadlock)."""
    locks = RoomLocks()
    both_hold = threading.Barrier(2, timeout=5)
    done: list[int] = []

    def worker(mine: int, other: int) -> None:
        with locks.hold(mine):
            both_hold.wait()
            with locks.hold(other), locks.hold(mine):  # the other room: not taken; mine: re-entered
                done.append(mine)

    threads = [threading.Thread(target=worker, args=(a, b)) for a, b in ((1, 2), (2, 1))]
    for th in threads:
        th.start()
    for th in threads:
        th.join(5)
    assert sorted(done) == [1, 2]
