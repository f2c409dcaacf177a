"""Replies that rmw could not send at once (client matched late) go out on a later attempt."""

import warnings

from minjerk_ros import replies
import pytest


class FakeService:
    """A service whose send_response times out (as rclpy reports it) a given number of times."""

    def __init__(self, name, timeouts):
        self.srv_name = name
        self.timeouts = timeouts
        self.sent = []
        self.attempts = 0

    def send_response(self, response, header):
        self.attempts += 1
        if self.timeouts > 0:
            self.timeouts -= 1
            warnings.warn('failed to send response (timeout): client will not receive '
                          'response, at ./src/rmw_response.cpp:126', RuntimeWarning)
            return
        self.sent.append((response, header))


class FakeNode:
    """What ResendOnTimeout uses of a node: services, a timer, a logger."""

    def __init__(self, services):
        self.services = services
        self.timers = []
        self.errors = []
        self.warnings = []

    def create_timer(self, period, callback, clock=None):
        self.timers.append((period, callback))

    def get_logger(self):
        node = self

        class Logger:
            def error(self, text):
                node.errors.append(text)

            def warning(self, text):
                node.warnings.append(text)
        return Logger()


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


@pytest.mark.parametrize('timeouts', [0, 1, 3])
def test_a_timed_out_reply_is_sent_again_until_it_goes_out(timeouts):
    service = FakeService('/minjerk/start', timeouts)
    clock = Clock()
    node = FakeNode([service])
    resend = replies.ResendOnTimeout(node, monotonic=clock)
    ((period, retry),) = node.timers
    assert period == replies.RETRY_PERIOD
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # the timeout warning is handled, not shown
        service.send_response('reply', 'header')
        for _ in range(5):
            clock.now += period
            retry()
    assert service.sent == [('reply', 'header')]  # exactly once
    assert service.attempts == timeouts + 1
    assert resend.resent == (1 if timeouts else 0) and node.errors == []
    assert len(node.warnings) == resend.resent
    assert all('/minjerk/start: reply sent again' in text for text in node.warnings)


def test_a_reply_that_never_goes_out_is_given_up_with_an_error():
    service = FakeService('/minjerk/stop', 10 ** 6)
    clock = Clock()
    node = FakeNode([service])
    resend = replies.ResendOnTimeout(node, monotonic=clock)
    ((period, retry),) = node.timers
    service.send_response('reply', 'header')
    while clock.now < 100.0 + replies.RETRY_FOR + 1.0:
        clock.now += period
        retry()
    assert service.sent == [] and resend.given_up == 1
    (error,) = node.errors
    assert '/minjerk/stop' in error and 'not delivered' in error
    attempts = service.attempts
    retry()
    assert service.attempts == attempts  # no more attempts


def test_other_warnings_pass_through():
    def send(response, header):
        warnings.warn('something else', RuntimeWarning)

    with pytest.warns(RuntimeWarning, match='something else'):
        assert replies.send_or_report(send, 'r', 'h')
