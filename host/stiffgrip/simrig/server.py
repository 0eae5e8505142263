"""The simulated rig's loopback HTTP server: its cameras as MJPEG streams, and its side channel.

    GET  /camera/<name>.mjpg   multipart/x-mixed-replace JPEG stream (what IP cameras serve,
                               and what OpenCV's VideoCapture opens by URL)
    GET  /camera/<name>.jpg    the newest frame alone
    GET  /truth                the simulation's truth (`control.RigControl.truth_document`)
    GET  /truth/now            the truth now, small enough to poll (`now_document`)
    POST /schedule             faults and damage: a JSON list (`control.RigControl.schedule`)
    POST /person/<action>      what a person at the rig does, a JSON object
                               (`control.RigControl.act`; `simrig.person.RigPerson` sends it)
    GET  /                     what is served here

The cameras' process serves the cameras, the devices' process the side channel
(`simrig.camera_process` says why they are apart). It listens on 127.0.0.1 only. Each client
is served by its own thread, so a slow reader holds up no one else; its socket's send buffer
is kept to about two frames, so a reader that stalls finds the newest frame when it comes
back, not a backlog.
"""

from __future__ import annotations

import json
import socket
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Protocol

from .camera_streams import CameraStream, StreamClosed

BOUNDARY = "stiffgrip-frame"
FRAME_WAIT_S = 1.0  # a frozen camera: the stream stays open, sending nothing
SEND_BUFFER_BYTES = 64 * 1024
MAX_REQUEST_BYTES = 1 << 20
PERSON_PATH = "/person/"


class SideChannel(Protocol):
    """What the server asks of the side channel (`control.RigControl`)."""

    def truth_document(self) -> dict[str, Any]: ...

    def now_document(self) -> dict[str, Any]: ...

    def schedule(self, events: Any) -> list[str]:
        """ValueError, with the reason, for a request that cannot be done."""
        ...

    def act(self, action: str, request: Any) -> dict[str, Any]:
        """ValueError, with the reason, for a request that cannot be done."""
        ...


class RigServer:
    """Serves cameras and control on 127.0.0.1:port (0: a free port). Call `close()`."""

    def __init__(self, cameras: dict[str, CameraStream], control: SideChannel | None,
                 port: int = 0) -> None:
        self.cameras, self.control = cameras, control
        handler = type("RigRequestHandler", (_Handler,), {"rig": self})
        self._httpd = ThreadingHTTPServer(("127.0.0.1", port), handler)
        self._httpd.daemon_threads = True
        self.port = self._httpd.server_address[1]
        self.url = f"http://127.0.0.1:{self.port}"
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._httpd.serve_forever,
                                        kwargs={"poll_interval": 0.1}, name="rig-http",
                                        daemon=True)
        self._thread.start()

    def camera_url(self, name: str) -> str:
        return f"{self.url}/camera/{name}.mjpg"

    @property
    def closing(self) -> bool:
        return self._closing.is_set()

    def close(self) -> None:
        self._closing.set()
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=2.0)


class _Handler(BaseHTTPRequestHandler):
    rig: RigServer
    protocol_version = "HTTP/1.0"

    def log_message(self, format: str, *args: Any) -> None:
        """Quiet: a session's cameras open and close these streams as a matter of course."""

    def do_GET(self) -> None:
        path = self.path.split("?", 1)[0]
        control = self.rig.control
        if path == "/":
            index: dict[str, Any] = {"cameras": {name: self.rig.camera_url(name)
                                                 for name in self.rig.cameras}}
            if control is not None:
                index.update(truth=f"{self.rig.url}/truth", schedule=f"{self.rig.url}/schedule",
                             person=f"{self.rig.url}/person/<action>")
            self._send_json(index)
        elif path == "/truth" and control is not None:
            self._send_json(control.truth_document())
        elif path == "/truth/now" and control is not None:
            self._send_json(control.now_document())
        elif path.startswith("/camera/") and path.endswith((".mjpg", ".jpg")):
            name, _, kind = path[len("/camera/"):].rpartition(".")
            camera = self.rig.cameras.get(name)
            if camera is None:
                self._send_json({"error": f"no camera {name!r}; cameras: "
                                 f"{', '.join(self.rig.cameras)}"}, HTTPStatus.NOT_FOUND)
            elif kind == "jpg":
                self._send_still(camera)
            else:
                self._send_stream(camera)
        else:
            self._send_json({"error": f"nothing at {path}"}, HTTPStatus.NOT_FOUND)

    def do_POST(self) -> None:
        control = self.rig.control
        path = self.path.split("?", 1)[0]
        person = path.startswith(PERSON_PATH) and len(path) > len(PERSON_PATH)
        if control is None or not (path == "/schedule" or person):
            self._send_json({"error": f"nothing to post at {self.path}"}, HTTPStatus.NOT_FOUND)
            return
        length = int(self.headers.get("Content-Length") or 0)
        if not 0 < length <= MAX_REQUEST_BYTES:
            what = "a JSON object" if person else "a JSON list of events"
            self._send_json({"error": f"send {what}"}, HTTPStatus.BAD_REQUEST)
            return
        try:
            request = json.loads(self.rfile.read(length))
            if person:
                reply = {"person": control.act(path[len(PERSON_PATH):], request)}
            else:
                reply = {"scheduled": control.schedule(request)}
        except ValueError as error:  # bad JSON, or a request the rig refuses
            self._send_json({"error": str(error)}, HTTPStatus.BAD_REQUEST)
            return
        self._send_json(reply)

    # ------------------------------------------------------------------ replies
    def _send_json(self, document: Any, status: HTTPStatus = HTTPStatus.OK) -> None:
        body = json.dumps(document).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def _send_still(self, camera: CameraStream) -> None:
        try:
            frame = camera.next_frame(0, FRAME_WAIT_S)
        except StreamClosed:
            frame = None
        if frame is None:
            self._send_json({"error": f"camera {camera.name} delivers no frame"},
                            HTTPStatus.SERVICE_UNAVAILABLE)
            return
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "image/jpeg")
        self.send_header("Content-Length", str(len(frame.jpeg)))
        self.send_header("X-Capture-Time", f"{frame.t_s:.6f}")  # s, the rig's clock
        self.end_headers()
        self.wfile.write(frame.jpeg)

    def _send_stream(self, camera: CameraStream) -> None:
        self.connection.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        self.send_header("Cache-Control", "no-cache")
        self.end_headers()
        sequence = 0
        try:
            while not self.rig.closing:
                frame = camera.next_frame(sequence, FRAME_WAIT_S)
                if frame is None:
                    continue
                sequence = frame.sequence
                # The capture time rides along for readers that look (OpenCV does not).
                self.wfile.write(f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                                 f"Content-Length: {len(frame.jpeg)}\r\n"
                                 f"X-Capture-Time: {frame.t_s:.6f}\r\n\r\n".encode()
                                 + frame.jpeg + b"\r\n")
                self.wfile.flush()
        except (StreamClosed, BrokenPipeError, ConnectionResetError):
            return  # the camera closed, or the reader went away
