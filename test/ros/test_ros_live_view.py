"""foxglove_view: a real WebSocket client connects, sees the channels, subscribes, receives."""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import threading
import time

from nav_msgs.msg import Odometry
import pytest

from cob_icm_controller.ros.live_view import LiveViewNode

websockets = pytest.importorskip('websockets')


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


class Client:
    """A WebSocket client in a thread of its own: subscribes to named channels, keeps messages."""

    def __init__(self, port: int, topics) -> None:
        self.port, self.topics = port, set(topics)
        self.server_info = None
        self.channels: dict = {}
        self.counts: dict = {}                   # {subscription id: messages received}
        self.error = None
        self.done = threading.Event()
        self.thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)
        self.thread.start()

    async def _run(self) -> None:
        deadline = time.monotonic() + 30.0
        while not self.done.is_set():                 # until the server is up
            try:
                await self._session()
                return
            except OSError as exc:                    # refused: not listening yet
                if time.monotonic() > deadline:
                    self.error = exc
                    return
                await asyncio.sleep(0.05)
            except Exception as exc:       # noqa: BLE001 - reported by the test
                self.error = exc
                return

    async def _session(self) -> None:
        async with websockets.connect(f'ws://127.0.0.1:{self.port}',
                                      subprotocols=['foxglove.sdk.v1']) as ws:
            subscribed = set()
            deadline = time.monotonic() + 20.0
            while not self.done.is_set() and time.monotonic() < deadline:
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.2)
                except asyncio.TimeoutError:
                    continue
                except websockets.exceptions.ConnectionClosed:
                    return                              # the server went: the run ended
                if isinstance(frame, bytes):
                    if frame[0] == 1:                   # a message: counted, not kept
                        sub_id = struct.unpack_from('<I', frame, 1)[0]
                        self.counts[sub_id] = self.counts.get(sub_id, 0) + 1
                    continue
                msg = json.loads(frame)
                if msg.get('op') == 'serverInfo':
                    self.server_info = msg
                elif msg.get('op') == 'advertise':
                    for ch in msg['channels']:
                        self.channels[ch['id']] = ch
                    want = [{'id': cid, 'channelId': cid} for cid, ch in self.channels.items()
                            if ch['topic'] in self.topics and cid not in subscribed]
                    if want:
                        subscribed.update(w['id'] for w in want)
                        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': want}))

    def received(self) -> dict:
        """Return {topic: count} of the binary messages (opcode 1) received."""
        counts: dict = {}
        for sub_id, n in list(self.counts.items()):
            topic = self.channels[sub_id]['topic']
            counts[topic] = counts.get(topic, 0) + n
        return counts

    def close(self) -> None:
        self.done.set()
        self.thread.join(5.0)


def test_a_websocket_client_sees_and_receives_the_live_system(rig, context):
    r = rig({'odom': Odometry})
    port = free_port()
    view = LiveViewNode(context=context, overrides={'port': port})
    r.executor.add_node(view)
    client = Client(port, ['/tf', '/scene', '/odom', '/metrics', '/icm_state'])
    try:
        deadline = time.monotonic() + 20.0
        want = {'/tf', '/scene', '/odom', '/metrics', '/icm_state'}
        while not want <= set(client.received()):
            assert client.error is None, client.error
            assert time.monotonic() < deadline, (client.channels, client.received())
            r.run_for(0.05, lambda t: r.tap.twist('cmd_vel', 0.2, 0.0, 0.3))
            # a pause between steps, so that the client's thread gets the interpreter: the
            # lockstep alone keeps it busy, and the client took seconds to read the
            # server's first frames
            time.sleep(0.005)
        assert client.server_info['name'] == 'cob_icm_controller'
        topics = {ch['topic']: ch for ch in client.channels.values()}
        assert topics['/tf']['schemaName'] == 'foxglove.FrameTransforms'
        assert topics['/scene']['schemaName'] == 'foxglove.SceneUpdate'
        assert topics['/metrics']['encoding'] == 'json'
        assert {'/joint_states', '/icm_target'} <= set(topics)
    finally:
        client.close()
        r.executor.remove_node(view)
        view.close()
        view.destroy_node()


def test_a_port_out_of_range_is_one_line(context):
    from cob_icm_controller.ros.runtime import StartupError
    with pytest.raises(StartupError, match='port'):
        LiveViewNode(context=context, overrides={'port': 70000})


def test_demo_serves_its_run_to_a_websocket_client(tmp_path):
    """cob-icm demo --foxglove: the client receives the run's transforms while it runs."""
    from cob_icm_controller.ros.demo import run_demo
    port = free_port()
    client = Client(port, ['/tf', '/odom'])
    box = {}
    try:
        # the client retries until the demo's server is up; the demo runs 4 s of real time
        def run():
            box['result'] = run_demo('fig8', duration=4.0, out=tmp_path, fast=False,
                                     record=False, foxglove=port)
        thread = threading.Thread(target=run)
        thread.start()
        thread.join(60.0)
        assert client.error is None, client.error
        assert 'result' in box
        counts = client.received()
        assert counts.get('/tf', 0) > 10 and counts.get('/odom', 0) > 10, counts
    finally:
        client.close()


def test_a_port_in_use_is_one_line(context):
    from cob_icm_controller.ros.runtime import StartupError
    port = free_port()
    first = LiveViewNode(context=context, overrides={'port': port})
    try:
        with pytest.raises(StartupError, match=f'cannot serve on 127.0.0.1:{port}'):
            LiveViewNode('second_view', context=context, overrides={'port': port})
    finally:
        first.close()
        first.destroy_node()
