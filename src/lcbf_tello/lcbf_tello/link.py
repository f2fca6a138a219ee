"""The link to one Tello through djitellopy, with bounded waits.

djitellopy's defaults would block for 7 s per try (its timeouts are bound when the class is
defined), so every command here passes an explicit integer timeout and its own retry count, and
runs on one worker thread: the caller gets a Future and never waits on the drone.
rc goes out directly (no reply is expected); djitellopy drops an rc sent within 1 ms of the
previous one, so the bridge's rc rate stays far below that.
"""
from concurrent.futures import ThreadPoolExecutor

from djitellopy import Tello

from .telemetry import from_fields


class TelloLink:
    def __init__(self, host, command_timeout=2, retries=2):
        self.tello = Tello(host, retry_count=1)
        self.timeout, self.retries = int(command_timeout), int(retries)
        self.worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix='tello-link')
        self._last_state = None

    def command(self, text):
        """Future of (ok, response): `text` sent up to 1 + retries times until the drone answers ok."""
        return self.worker.submit(self._command, text)

    def _command(self, text):
        response = ''
        for _ in range(1 + self.retries):
            response = self.tello.send_command_with_return(text, timeout=self.timeout)
            if 'ok' in response.lower():
                return True, response
        return False, response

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
        """Stop the worker and close djitellopy's command socket (its state thread is a daemon)."""
        self.worker.shutdown(wait=False, cancel_futures=True)
        import djitellopy.tello as tello_module
        try:
            tello_module.client_socket.close()
        except (AttributeError, OSError):
            pass
