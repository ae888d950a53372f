"""Subscribing to kestrel services from Python with the PyPI `iceoryx2` package.

kestrel pairs every publish-subscribe service with an event service of the same name and
notifies it after each publish, so a subscriber sleeps on a WaitSet instead of polling.
Services are opened, never created, here: the kestrel daemons create them with the settings
of daemons/lib/runtime/src/settings.rs, and a consumer must not race them with other settings.
"""

import ctypes
import sys
import time

import iceoryx2 as iox2

from .types import TOPICS, service_name


# iceoryx2's open errors that say the daemon is not up yet, or is restarting or cleaning up
# after a killed one: worth waiting for. Any other (types, permissions, versions) is raised.
_NOT_UP_YET = {"DoesNotExist", "IsMarkedForDestruction", "HangsInCreation", "ServiceInCorruptedState"}


class Subscription:
    """A subscriber to one kestrel topic plus the listener of its event service."""

    def __init__(self, node, prefix, topic, open_timeout_s=None):
        """Opens `topic`'s services under `prefix`. The daemon that creates them may not be up
        yet (a controller started before kestrel, or while a daemon restarts): this waits for
        it, saying so on stderr after a second, for as long as it takes (`open_timeout_s`
        None, the default) or that many seconds, then raises iceoryx2's open error. An error
        waiting cannot mend (incompatible types, no permission) is raised at once."""
        if topic not in TOPICS:
            raise ValueError(f"{topic!r} is not a kestrel topic; known: {', '.join(TOPICS)}")
        payload, header = TOPICS[topic]
        self.topic = topic
        self.payload_type = payload
        self.is_chunk = header is not None
        name = iox2.ServiceName.new(service_name(prefix, topic))
        started = time.monotonic()
        said = False
        while True:
            try:
                if self.is_chunk:
                    builder = node.service_builder(name).publish_subscribe(iox2.Slice[payload]).user_header(header)
                else:
                    builder = node.service_builder(name).publish_subscribe(payload)
                self._service = builder.open()
                self._event = node.service_builder(name).event().open()
                break
            except (iox2.PublishSubscribeOpenError, iox2.EventOpenError) as e:
                waited = time.monotonic() - started
                if e.args[:1] and e.args[0] not in _NOT_UP_YET:
                    raise  # wrong types, permissions, versions: waiting would not help
                if open_timeout_s is not None and waited > open_timeout_s:
                    raise
                if not said and waited > 1.0:
                    print(f"kestrel: waiting for {service_name(prefix, topic)} "
                          f"(is kestrel running with the prefix {prefix!r}?)", file=sys.stderr, flush=True)
                    said = True
                time.sleep(0.05)
        self.subscriber = self._service.subscriber_builder().create()
        self.listener = self._event.listener_builder().create()

    def receive(self):
        """The next sample or None. Fixed-size topics give a copy of the payload struct;
        chunk topics give (copy of the header, list of copies of the elements)."""
        sample = self.subscriber.receive()
        if sample is None:
            return None
        if not self.is_chunk:
            return self.payload_type.from_buffer_copy(sample.payload().contents)
        header = sample.user_header().contents
        header_copy = type(header).from_buffer_copy(header)
        # Upstream issue 1533 (iceoryx2 0.10): Slice.len() counts bytes, not elements.
        payload = sample.payload()
        n = payload.len() // ctypes.sizeof(self.payload_type)
        elements = (self.payload_type * n).from_address(payload.as_ptr())
        return header_copy, [self.payload_type.from_buffer_copy(e) for e in elements]


def node(name="kestrel-python"):
    """An iceoryx2 node for kestrel clients."""
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    return iox2.NodeBuilder.new().name(iox2.NodeName.new(name)).create(iox2.ServiceType.Ipc)


def samples(subscriptions, idle_timeout_s=None):
    """Yields (subscription, sample) for every sample of `subscriptions`, sleeping on a
    WaitSet between them. Ends on SIGINT/SIGTERM, or when `idle_timeout_s` passes without
    a sample."""
    waitset = iox2.WaitSetBuilder.new().create(iox2.ServiceType.Ipc)
    # The guards keep the listeners attached; they must live as long as the loop.
    guards = [waitset.attach_notification(s.listener) for s in subscriptions]
    while True:
        got = False
        for s in subscriptions:
            s.listener.try_wait()
            while (x := s.receive()) is not None:
                got = True
                yield s, x
        if got:
            continue
        if idle_timeout_s is None:
            (_, result) = waitset.wait_and_process()
        else:
            (fired, result) = waitset.wait_and_process_with_timeout(iox2.Duration.from_secs_f64(idle_timeout_s))
            if not fired and result == iox2.WaitSetRunResult.AllEventsHandled:
                return
        if result in (iox2.WaitSetRunResult.TerminationRequest, iox2.WaitSetRunResult.Interrupt):
            del guards
            return
