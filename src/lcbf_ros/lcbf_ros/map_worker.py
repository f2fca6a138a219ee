"""Map messages read on a thread of their own, so a big map never holds up the 100 Hz control loop.

A 100 000-cube map took the filter 10 s to apply inside its callback (rclpy's deserialisation, the
spatial index, the cache diff), while the plant flew the last command.  Here the raw bytes of the
newest map message are parsed with numpy (marker_cdr), turned into a CubeWorld, diffed against the
map in use and, with a `prepare` hook, the filter's D(q) worked out near the changes and around the
robot on the worker thread; the control loop only swaps the result in (take), which costs
microseconds to milliseconds.  A map that arrives while another is being read replaces it: only the
newest counts.
"""
import threading
import time

from lcbf_core.dcache import changed_cubes

from .conversions import world_from_markers
from .marker_cdr import read_marker_array

PIECE = 5000        # cubes diffed between two chances for the control loop to run


def pause():
    """Let the control loop have the interpreter."""
    time.sleep(0)


class MapWorker:
    """submit(bytes) from the subscription; take() -> (world, changed cubes, prepared) or None, in the
    control loop."""

    def __init__(self, k, log, prepare=None):
        """k: the model's position dimension; log: a diagnostics.Throttle for refused maps; prepare(world,
        changed, pause): what the control loop will need to apply the map (or None), worked out here."""
        self.k, self.log, self.prepare = k, log, prepare
        self.applied = None                 # the world the control loop uses, as take() handed it over
        self._waiting = self._ready = None
        self._wake = threading.Event()
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name='map_worker', daemon=True)
        self._thread.start()

    def submit(self, data):
        self._waiting = data
        self._wake.set()

    def take(self):
        """(the newest world read since the last call, its changed cubes against the world in use, what
        prepare() made of it), or None when there is none.  The changed cubes and the prepared update
        are None when it was diffed against an older world than the one in use (two maps in quick
        succession): the caller works them out then."""
        ready, self._ready = self._ready, None
        if ready is None:
            return None
        world, base, changed, prepared = ready
        fresh = base is self.applied
        self.applied = world
        return (world, changed, prepared) if fresh else (world, None, None)

    def _run(self):
        while True:
            self._wake.wait()
            self._wake.clear()
            if self._stopping:
                return
            data, self._waiting = self._waiting, None
            if data is None:
                continue
            try:
                world = world_from_markers(self.k, read_marker_array(data))
            except ValueError as e:
                self.log.error(f'map/obstacles refused, keeping the last good map: {e}')
                continue
            base = self.applied
            changed = None if base is None else changed_cubes(base, world, PIECE, pause)
            prepared = None if changed is None or self.prepare is None else self.prepare(world, changed, pause)
            self._ready = (world, base, changed, prepared)

    def stop(self):
        self._stopping = True
        self._wake.set()
        self._thread.join(timeout=2.0)
