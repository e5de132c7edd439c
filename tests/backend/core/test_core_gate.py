"""The Gate: permits handed over FIFO between coroutines of different loops and threads, no
permit lost on timeout or cancellation."""

from __future__ import annotations

import asyncio
import threading
import time

import pytest

from backend.core.gate import Gate, GateTimeout


def test_coroutines_queue_and_timeout() -> None:
    gate = Gate(1)

    async def main() -> list[str]:
        order: list[str] = []
        await gate.acquire(1)

        async def waiter(name: str) -> None:
            await gate.acquire(5)
            order.append(name)
            gate.release()

        tasks = [asyncio.create_task(waiter(n)) for n in "abc"]
        await asyncio.sleep(0.05)
        with pytest.raises(GateTimeout):
            await gate.acquire(0.05)  # queued behind a, b, c and times out: no permit lost
        gate.release()
        await asyncio.gather(*tasks)
        return order

    assert asyncio.run(main()) == ["a", "b", "c"]
    gate.acquire_blocking(0.1)  # the permit is back
    gate.release()


def test_cancelled_waiter_passes_the_permit_on() -> None:
    gate = Gate(1)

    async def main() -> None:
        await gate.acquire(1)
        t = asyncio.create_task(gate.acquire(5))
        await asyncio.sleep(0.02)
        t.cancel()
        gate.release()
        with pytest.raises(asyncio.CancelledError):
            await t
        await asyncio.wait_for(gate.acquire(1), 2)

    asyncio.run(main())


def test_threads_and_loops_share_one_gate() -> None:
    gate = Gate(2)
    inside = [0]
    peak = [0]
    lock = threading.Lock()

    def enter_exit() -> None:
        with lock:
            inside[0] += 1
            peak[0] = max(peak[0], inside[0])
        time.sleep(0.005)
        with lock:
            inside[0] -= 1

    def thread_worker() -> None:
        for _ in range(20):
            gate.acquire_blocking(5)
            enter_exit()
            gate.release()

    def loop_worker() -> None:
        async def main() -> None:
            for _ in range(20):
                await gate.acquire(5)
                await asyncio.to_thread(enter_exit)
                gate.release()

        asyncio.run(main())

    workers = [threading.Thread(target=f) for f in (thread_worker, loop_worker) * 3]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    assert peak[0] <= 2 and inside[0] == 0
    gate.acquire_blocking(0.1)
    gate.acquire_blocking(0.1)
    with pytest.raises(GateTimeout):
        gate.acquire_blocking(0.05)


def test_bulk_waiters_queue_behind_ordinary_ones_but_are_not_starved() -> None:
    from backend.core.gate import BULK_EVERY

    async def go() -> list[str]:
        gate = Gate(1)
        await gate.acquire(1.0)  # held
        order: list[str] = []

        async def take(name: str, bulk: bool) -> None:
            await gate.acquire(5.0, bulk=bulk)
            order.append(name)
            await asyncio.sleep(0)
            gate.release()

        tasks = [asyncio.create_task(take(f"b{k}", True)) for k in range(2)]
        await asyncio.sleep(0.01)
        tasks += [asyncio.create_task(take(f"o{k}", False)) for k in range(BULK_EVERY + 2)]
        await asyncio.sleep(0.01)
        gate.release()
        await asyncio.wait_for(asyncio.gather(*tasks), 5.0)
        return order

    order = asyncio.run(go())
    # the ordinary waiters go first although they queued later, BULK_EVERY in a row at most
    assert order[:BULK_EVERY] == [f"o{k}" for k in range(BULK_EVERY)]
    assert order[BULK_EVERY] == "b0"
    assert sorted(order) == sorted(
        [f"b{k}" for k in range(2)] + [f"o{k}" for k in range(BULK_EVERY + 2)]
    )
    assert order.index("b1") > order.index("b0")


def test_a_bulk_waiter_that_times_out_leaves_the_queue() -> None:
    async def go() -> None:
        gate = Gate(1)
        await gate.acquire(1.0)
        with pytest.raises(GateTimeout):
            await gate.acquire(0.05, bulk=True)
        gate.release()
        await asyncio.wait_for(gate.acquire(0.5), 1.0)  # free again: nobody stale in the queue
        gate.release()

    asyncio.run(go())


def test_a_first_waiter_is_served_before_ordinary_and_bulk_ones() -> None:
    gate = Gate(1)
    order: list[str] = []

    async def main() -> None:
        await gate.acquire(1)  # the holder

        async def waiter(name: str, bulk: bool) -> None:
            await gate.acquire(5, bulk=bulk)
            order.append(name)
            gate.release()

        tasks = [asyncio.create_task(waiter("ordinary", False)),
                 asyncio.create_task(waiter("bulk", True))]  # fmt: skip
        await asyncio.sleep(0.05)

        def first() -> None:
            gate.acquire_blocking(5, first=True)
            order.append("first")
            gate.release()

        t = threading.Thread(target=first)
        t.start()
        while not gate._first:  # queued last
            await asyncio.sleep(0.01)
        gate.release()
        await asyncio.gather(*tasks)
        t.join()

    asyncio.run(main())
    assert order == ["first", "ordinary", "bulk"]


def test_a_first_waiter_that_times_out_leaves_the_queue() -> None:
    gate = Gate(1)
    gate.acquire_blocking(1)
    with pytest.raises(GateTimeout):
        gate.acquire_blocking(0.05, first=True)
    gate.release()
    gate.acquire_blocking(0.1)  # the permit was not handed to the gone waiter
    gate.release()
