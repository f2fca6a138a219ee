"""The link to one Tello through djitellopy, with bounded waits.

djitellopy's defaults would block for 7 s per try (its timeouts are bound when the class is
defined), so every command here passes an explicit integer timeout and its own retry count, and
runs on one worker thread: the caller gets a Future and never waits on the drone.
rc goes out directly (no reply is expected); djitellopy drops an rc sent within 1 ms of the
previous one, so the bridge's rc rate stays far below that.

Each command's round trip is timed here, to the millisecond (djitellopy's own wait polls its replies
every 0.1 s): half of it is the link's one-way delay, which the bridge adds to the age of the telemetry.
"""
import collections
import statistics
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import djitellopy.tello as tello_module
from djitellopy import Tello

from .telemetry import from_fields

ROUND_TRIPS = 9          # commands whose round trips the telemetry's age is taken from (keepalive every few s)


class TelloLink:
    """One drone's link.  djitellopy shares one command socket and one state socket between every drone of the
    process (its module globals), routing replies and state packets by the sender's address: several links,
    one per drone address, fly a fleet from one process (station mode).  The last link closed closes it."""

    open_links, _count_lock = 0, threading.Lock()

    def __init__(self, host, command_timeout=2, retries=2):
        self.tello = Tello(host, retry_count=1)
        with TelloLink._count_lock:
            TelloLink.open_links += 1
        self.timeout, self.retries = int(command_timeout), int(retries)
        self.worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix='tello-link')
        self._last_state = None
        self._round_trips = collections.deque(maxlen=ROUND_TRIPS)      # s, of the commands answered

    def command(self, text):
        """Future of (ok, response): `text` sent up to 1 + retries times until the drone answers ok."""
        return self.worker.submit(self._command, text)

    def _command(self, text):
        response = ''
        for _ in range(1 + self.retries):
            response = self._send(text)
            if 'ok' in response.lower():
                return True, response
        return False, response

    def _send(self, text):
        """djitellopy's send_command_with_return with a 1 ms wait for the reply, timed (round_trip); as there,
        at least TIME_BTW_COMMANDS after the last reply (a drone sent commands back to back ignores some)."""
        spacing = self.tello.TIME_BTW_COMMANDS - (time.time() - self.tello.last_received_command_timestamp)
        if spacing > 0:
            time.sleep(spacing)
        responses = self.tello.get_own_udp_object()['responses']
        responses.clear()                       # a late reply to an earlier try is not this one's
        sent = time.monotonic()
        tello_module.client_socket.sendto(text.encode('utf-8'), self.tello.address)
        while not responses:
            if time.monotonic() - sent > self.timeout:
                return f"Aborting command '{text}'. Did not receive a response after {self.timeout} seconds"
            time.sleep(0.001)
        self._round_trips.append(time.monotonic() - sent)
        self.tello.last_received_command_timestamp = time.time()
        try:
            return responses.pop(0).decode('utf-8').rstrip('\r\n')
        except UnicodeDecodeError:
            return 'response decode error'

    def round_trip(self):
        """The median round trip (s) of the last ROUND_TRIPS commands answered, or None before the first."""
        return statistics.median(self._round_trips) if self._round_trips else None

    def rc(self, a, b, c, d):
        self.tello.send_rc_control(a, b, c, d)

    def new_state(self):
        """Telemetry of the newest state packet if one arrived since the last call, else None.

        djitellopy's receiver thread replaces its state dict on every packet; a new object is a new packet.
        """
        state = self.tello.get_current_state()
        if not state or state is self._last_state:
            return None
        self._last_state = state
        return from_fields(state)

    def close(self):
        """Stop the worker; the last link closes djitellopy's command socket (its state thread is a daemon)."""
        self.worker.shutdown(wait=False, cancel_futures=True)
        with TelloLink._count_lock:
            TelloLink.open_links -= 1
            if TelloLink.open_links > 0:
                return
        try:
            tello_module.client_socket.close()
        except (AttributeError, OSError):
            pass
