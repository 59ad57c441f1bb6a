"""Two threads commanding one gateway: each command is sent and answered before the next, the
motion ids follow the order of the answers, and a motion replaces the one running before it."""

import threading

import canjoint

COMMANDS = 40


def test_two_threads_are_serialised():
    with canjoint.Gateway() as gw:
        gw.hold()
        ids = {"a": [], "b": []}
        start = threading.Barrier(2)

        def commander(name, velocity):
            start.wait()
            for _ in range(COMMANDS):
                ids[name].append(gw.velocity(velocity).id)

        threads = [
            threading.Thread(target=commander, args=("a", 0.05)),
            threading.Thread(target=commander, args=("b", -0.05)),
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        # One id per command, none twice, with no gap: each command was answered before the
        # next was sent; each thread's in the order it sent them.
        every = ids["a"] + ids["b"]
        assert len(set(every)) == 2 * COMMANDS
        assert sorted(every) == list(range(2, 2 + 2 * COMMANDS))
        assert ids["a"] == sorted(ids["a"]) and ids["b"] == sorted(ids["b"])
        # The last command answered is the motion that runs.
        last = next(iter(gw.subscribe()))
        assert last.motion_id[0] == max(every)


def test_a_wait_in_one_thread_ends_when_another_replaces_its_motion():
    with canjoint.Gateway(real_time=True) as gw:
        sine = gw.sine(0.05, 0.5, duration_s=60.0)
        result = {}
        waiter = threading.Thread(target=lambda: result.update(m=sine.wait(timeout=30)))
        waiter.start()
        next(iter(gw.subscribe()))
        gw.hold()  # from this thread, while the other waits
        waiter.join(timeout=30)
        assert not waiter.is_alive()
        assert sine.done()
        assert result["m"] is not None
