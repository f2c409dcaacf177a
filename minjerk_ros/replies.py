"""
Service replies that are not lost when the client's reply reader is matched late.

The cause of lost replies with several concurrent clients (issue 12): before
rmw_fastrtps writes a reply it waits up to 100 ms for the client's reply
reader to be matched (discovery of a client that has just appeared, slower
on a loaded machine); then ``rcl_send_response`` returns RCL_RET_TIMEOUT,
and rclpy's ``Service.send_response`` only emits a RuntimeWarning
("failed to send response (timeout): client will not receive response")
and drops the reply. The client waits forever.

``ResendOnTimeout`` wraps ``send_response`` of every service of a node:
a reply that timed out is sent again from a timer on the steady clock,
``RETRY_PERIOD`` apart, until it goes out or ``RETRY_FOR`` seconds have
passed (then an error is logged naming the service).
"""

import time
import warnings

from rclpy.clock import Clock, ClockType

RETRY_PERIOD = 0.05  # s between attempts
RETRY_FOR = 30.0  # s, then the reply is given up (the client has most likely gone);
# discovery of a new client took over 5 s on a loaded 2-core machine
_TIMEOUT_TEXT = 'failed to send response (timeout)'


def send_or_report(send, response, header):
    """Call ``send(response, header)``; return False if rclpy reported a send timeout."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always', RuntimeWarning)
        send(response, header)
    timed_out = False
    for warning in caught:
        if issubclass(warning.category, RuntimeWarning) and \
                _TIMEOUT_TEXT in str(warning.message):
            timed_out = True
        else:
            warnings.warn_explicit(warning.message, warning.category, warning.filename,
                                   warning.lineno)
    return not timed_out


class ResendOnTimeout:
    """Resend the replies of ``services`` (default: all of ``node``'s) that timed out."""

    def __init__(self, node, services=None, monotonic=time.monotonic):
        self._node = node
        self._monotonic = monotonic
        self._pending = []  # [service name, send, response, header, give-up time]
        self.resent = 0  # replies that went out on a later attempt
        self.given_up = 0
        for service in (node.services if services is None else services):
            self.wrap(service)
        self._timer = node.create_timer(
            RETRY_PERIOD, self.retry, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def wrap(self, service):
        """Make ``service.send_response`` queue a timed-out reply for another attempt."""
        send = service.send_response
        name = service.srv_name

        def send_response(response, header):
            if not send_or_report(send, response, header):
                self._pending.append([name, send, response, header,
                                      self._monotonic() + RETRY_FOR])

        service.send_response = send_response

    def retry(self):
        """Try the queued replies again (from the timer)."""
        pending, self._pending = self._pending, []
        now = self._monotonic()
        for item in pending:
            name, send, response, header, give_up = item
            if send_or_report(send, response, header):
                self.resent += 1
                self._node.get_logger().warning(
                    f'{name}: reply sent again, {RETRY_FOR - (give_up - now)!r} s late (rmw '
                    f"timed out waiting for the client's reply reader at the first attempt)")
            elif now < give_up:
                self._pending.append(item)
            else:
                self.given_up += 1
                self._node.get_logger().error(
                    f"{name}: reply not delivered: the client's reply reader was not "
                    f'matched within {RETRY_FOR!r} s')
