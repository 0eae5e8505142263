"""The live view (`session.present.view_server.SessionView`): served on 127.0.0.1 only, its
snapshot from a real fast session, the lazily encoded camera frame,
and the page in headless Chromium."""

from __future__ import annotations

import contextlib
import http.client
import ipaddress
import json
import shutil
import socket
import subprocess
import threading
import urllib.error
import urllib.request
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pytest

from browser import console_lines, run_chromium
from conftest import require_tools
from stiffgrip.estimation.pipeline import StiffnessPipeline
from stiffgrip.estimation.recording import feed, merged_events
from stiffgrip.session.config import session_pipeline_config
from stiffgrip.session.fast_session import run_fast_session
from stiffgrip.session.machine import PHASES
from stiffgrip.session.observer import SessionObserver
from stiffgrip.session.present.view_server import SessionView, ViewServerError, check_loopback_host

VIRTUAL_TIME_MS = 30_000  # 150 polls of the page's 200 ms; virtual, so a second or two of wall


class Elements(HTMLParser):
    """Each element's attributes and text, by id, from a DOM dump."""

    def __init__(self, dom: str) -> None:
        super().__init__()
        self.attributes: dict[str, dict[str, str | None]] = {}
        self.text: dict[str, str] = {}
        self._open: list[str | None] = []
        self.feed(dom)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        identifier = dict(attrs).get("id")
        if identifier is not None:
            self.attributes[identifier] = dict(attrs)
            self.text[identifier] = ""
        if tag not in ("meta", "img", "br", "input", "link"):
            self._open.append(identifier)

    def handle_endtag(self, tag: str) -> None:
        if self._open and tag not in ("meta", "img", "br", "input", "link"):
            self._open.pop()

    def handle_data(self, data: str) -> None:
        for identifier in self._open:
            if identifier is not None:
                self.text[identifier] += data


def get(url: str) -> tuple[int, str, bytes]:
    with urllib.request.urlopen(url, timeout=10) as response:
        return response.status, response.headers["Content-Type"], response.read()


def non_loopback_addresses() -> set[str]:
    """This machine's addresses other than loopback (and link-local, which needs a scope)."""
    found: set[str] = set()
    with contextlib.suppress(OSError):
        found.update(str(info[4][0]) for info in socket.getaddrinfo(socket.gethostname(), None))
    if shutil.which("ip"):
        listing = subprocess.run(["ip", "-o", "addr", "show"], capture_output=True, text=True,
                                 check=False).stdout
        for line in listing.splitlines():
            fields = line.split()
            for family in ("inet", "inet6"):
                if family in fields:
                    found.add(fields[fields.index(family) + 1].split("/")[0])
    # The source address of the default route (a UDP connect sends nothing).
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.connect(("198.51.100.1", 9))
            found.add(probe.getsockname()[0])
    except OSError:
        pass
    addresses = set()
    for text in found:
        address = ipaddress.ip_address(text.split("%")[0])
        if not (address.is_loopback or address.is_link_local or address.is_unspecified):
            addresses.add(str(address))
    return addresses


class Detections(SessionObserver):
    """The camera frames a session reported: how many, and the last one's marker."""

    def __init__(self) -> None:
        self.count = 0
        self.last: tuple[float, float] | None = None

    def detection(self, t_s: float, camera: str, uv_px: tuple[float, float] | None,
                  frame: np.ndarray | None) -> None:
        if frame is not None:
            self.count += 1
            self.last = uv_px


@pytest.fixture(scope="module")
def fast_view():
    """A real fast session run through a live view (the view still serving)."""
    detections = Detections()
    with SessionView() as view:
        session = run_fast_session(seed=0, observers=[view, detections])
        yield session, view, detections


# ---------------------------------------------------------------------------- loopback only
@pytest.mark.parametrize("host", ["0.0.0.0", "", "192.0.2.2", "::1", "::", "localhost",
                                  "example.org"])
def test_refuses_every_host_but_loopback(host: str) -> None:
    with pytest.raises(ValueError, match=r"127\.0\.0\.1"):
        SessionView(host=host)
    assert check_loopback_host("127.0.0.1") == "127.0.0.1"


def test_page_is_served_on_loopback_and_nowhere_else() -> None:
    with SessionView() as view:
        host, port = view.server_address
        assert host == "127.0.0.1" and port > 0
        assert view.url == f"http://127.0.0.1:{port}/"
        status, content_type, page = get(view.url)
        assert status == 200 and content_type.startswith("text/html")
        text = page.decode()
        assert "<canvas" in text and "state.json" in text
        # No external resources: nothing fetched from another host.
        assert "http://" not in text and "https://" not in text and 'src="//' not in text
        for address in sorted(non_loopback_addresses()):
            with pytest.raises(ConnectionRefusedError):
                socket.create_connection((address, port), timeout=5).close()


@pytest.mark.parametrize(("host_header", "status"), [
    ("127.0.0.1", 200), ("localhost:8000", 200), ("[::1]:8000", 200),
    ("evil.example", 403), ("evil.example:{port}", 403), ("192.0.2.2:{port}", 403)])
def test_answers_only_to_a_loopback_host_header(host_header: str, status: int) -> None:
    """A page elsewhere that reaches 127.0.0.1 through its own name (DNS rebinding) is
    refused; a tunnel's other port is not."""
    with SessionView() as view:
        host, port = view.server_address
        connection = http.client.HTTPConnection(host, port, timeout=10)
        connection.putrequest("GET", "/state.json", skip_host=True)
        connection.putheader("Host", host_header.format(port=port))
        connection.endheaders()
        response = connection.getresponse()
        body = response.read()
        connection.close()
        assert response.status == status
        if status == 200:
            assert json.loads(body)["version"] == view.version


def test_a_taken_port_or_a_bad_one_is_a_clear_error() -> None:
    with SessionView() as first:
        _, port = first.server_address
        with pytest.raises(ViewServerError, match=rf"127\.0\.0\.1:{port}.*0 for a free one"):
            SessionView(port=port)
    for port in (-1, 70000, 1.5, True):
        with pytest.raises(ValueError, match=r"0\.\.65535"):
            SessionView(port=port)


def test_close_releases_the_port() -> None:
    view = SessionView()
    _, port = view.server_address
    view.close()
    view.close()  # idempotent
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", port), timeout=5).close()


# ---------------------------------------------------------------------------- the state
def test_fast_session_state_is_the_summary_in_cm_and_n(fast_view) -> None:
    session, view, detections = fast_view
    summary = session.summary
    status, content_type, body = get(view.url + "state.json")
    assert status == 200 and content_type == "application/json"
    state = json.loads(body)
    assert state == view.state()
    assert state["phase"] == PHASES[-1]
    assert state["stop"] == {"reason": summary["stop_reason"], "detail": summary["stop_detail"]}
    assert state["coefficients_cm_n"] == summary["coefficients_cm_n"]
    assert state["r2"] == summary["fit_r2"]
    assert len(state["points_cm_n"]) == summary["fit_samples"]
    points = np.array(state["points_cm_n"])
    assert points[:, 0].max() == pytest.approx(summary["max_compression_m"] * 100, rel=1e-12)
    fitted = [u for u in session.result.feed.updates if u.fitted]
    assert points[:, 1].tolist() == [u.force_n for u in fitted]
    curve = state["curve"]
    assert curve["x_cm"][-1] == pytest.approx(points[:, 0].max(), rel=1e-12)
    expected = session.result.pipeline.curve().force_n(np.array(curve["x_cm"]) / 100)
    assert curve["mean_n"] == pytest.approx(expected.tolist(), rel=1e-12)
    lower, mean, upper = (np.array(curve[k]) for k in ("lower_n", "mean_n", "upper_n"))
    assert np.all(lower < mean) and np.all(mean < upper)
    assert state["confidence"] == 0.95
    assert state["jaw_travel_cm"] is not None and state["force_n"] is not None
    if detections.count == 0:
        assert state["image"] is None
    else:
        assert state["image"]["frame"] == detections.count
        marker = None if detections.last is None else [float(c) for c in detections.last]
        assert state["image"]["marker_px"] == marker
        _, content_type, jpeg = get(view.url + "frame.jpg")
        assert content_type == "image/jpeg"
        assert cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR) is not None


def test_high_rate_hooks_do_not_build_snapshots(fast_view) -> None:
    session, _, _ = fast_view
    pipeline = session.result.pipeline
    updates = session.result.feed.updates
    with SessionView(refresh_s=3600) as view:
        first = view.version
        for update in updates:
            view.update(update, pipeline)
        # One snapshot (the first hook finds none due yet), not one per update.
        assert view.version == first + 1
        assert view.publish() == first + 2
        assert len(view.state()["points_cm_n"]) == sum(u.fitted for u in updates)


def test_camera_frame_is_encoded_only_when_asked_and_shows_the_marker() -> None:
    with SessionView() as view:
        with pytest.raises(urllib.error.HTTPError) as missing:
            get(view.url + "frame.jpg")
        assert missing.value.code == 404
        background = np.full((240, 320, 3), 100, np.uint8)
        for k in range(50):
            view.detection(0.01 * k, "front", (160.0, 120.0), background + k % 2)
        assert view.frames_encoded == 0
        view.publish()
        image = view.state()["image"]
        assert image == {"frame": 50, "camera": "front", "t_s": 0.49,
                         "marker_px": [160.0, 120.0]}
        for _ in range(2):
            status, content_type, jpeg = get(view.url + "frame.jpg?frame=50")
            assert status == 200 and content_type == "image/jpeg"
        assert view.frames_encoded == 1
        decoded = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert decoded.shape == background.shape
        blue, green, red = (int(c) for c in decoded[120, 160])
        assert red > 180 and blue < 80 and green < 80  # the red marker over a grey frame
        assert np.abs(decoded[10, 300].astype(int) - 100).max() < 10  # the frame elsewhere
        view.detection(0.5, "front", None, background)
        _, _, jpeg = get(view.url + "frame.jpg")
        assert view.frames_encoded == 2
        assert cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR) is not None


# ---------------------------------------------------------------------------- in Chromium
def test_chromium_shows_the_fast_sessions_result(fast_view, tmp_path: Path) -> None:
    require_tools("chromium")
    session, view, _ = fast_view
    dom, log = run_chromium(view.url, tmp_path / "profile", VIRTUAL_TIME_MS)
    elements = Elements(dom)
    state = view.state()
    assert elements.text["phase"] == PHASES[-1]
    assert elements.text["stop"].startswith(session.summary["stop_reason"])
    values = json.loads(elements.attributes["coefficients"]["data-values"])
    assert values == session.summary["coefficients_cm_n"]
    assert elements.text["coefficients"].startswith("F = ")
    assert json.loads(elements.attributes["r2"]["data-value"]) == session.summary["fit_r2"]
    assert elements.text["samples"] == str(session.summary["fit_samples"])
    assert int(elements.attributes["version"]["data-value"]) == state["version"]
    assert elements.text["status"] == "live"
    assert console_lines(log) == []


def test_chromium_follows_a_running_estimation(fast_view, tmp_path: Path) -> None:
    """States are published while the page runs: it must receive several and end on the last."""
    require_tools("chromium")
    session, _, _ = fast_view
    events = list(merged_events(session.result.feed.recording()))
    pipeline = StiffnessPipeline(session_pipeline_config())
    size = len(events) // 6 + 1
    chunks = [events[k:k + size] for k in range(0, len(events), size)]
    published: list[dict] = []
    done = threading.Event()

    with SessionView(refresh_s=3600) as view:
        def feed_chunk(chunk: list) -> None:
            for event in chunk:
                update = feed(pipeline, event)
                if update is not None:
                    view.update(update, pipeline)
            # A camera frame per chunk, its marker moving.
            frame = np.full((120, 160, 3), 80, np.uint8)
            view.detection(chunk[-1].t_s, "front", (40.0 + len(published), 60.0), frame)

        view.phase(0.0, "squeeze")
        feed_chunk(chunks[0])
        view.publish()
        published.append(view.state())

        def session_thread() -> None:
            # The session's side: one more chunk each time the page has asked again.
            seen = view.state_requests
            remaining = chunks[1:]
            while remaining and not done.is_set():
                if view.state_requests > seen:
                    seen = view.state_requests
                    feed_chunk(remaining.pop(0))
                    view.publish()
                    published.append(view.state())
                done.wait(0.001)
            update = pipeline.flush()
            if update is not None:
                view.update(update, pipeline)
            view.phase(events[-1].t_s, "hold")
            view.stop(events[-1].t_s, "target_compression", "replayed")
            published.append(view.state())

        worker = threading.Thread(target=session_thread, daemon=True)
        worker.start()
        dom, log = run_chromium(view.url, tmp_path / "profile", VIRTUAL_TIME_MS)
        done.set()
        worker.join(timeout=30)
        final = view.state()

    elements = Elements(dom)
    assert len(published) == len(chunks) + 1
    coefficients = [s["coefficients_cm_n"] for s in published]
    assert len({json.dumps(c) for c in coefficients}) >= 3  # the fit really moved
    assert final["coefficients_cm_n"] == pipeline.curve().coefficients_cm_n
    assert int(elements.attributes["version"]["data-value"]) == final["version"]
    assert int(elements.attributes["received"]["data-value"]) >= 3
    assert elements.text["phase"] == "hold"
    assert elements.text["stop"] == "target_compression: replayed"
    assert json.loads(elements.attributes["coefficients"]["data-values"]) == coefficients[-1]
    assert json.loads(elements.attributes["r2"]["data-value"]) == final["r2"]
    # The camera: the latest frame requested, its marker named.
    image = final["image"]
    assert image["frame"] == len(chunks)
    assert elements.attributes["camera"]["src"] == f"frame.jpg?frame={image['frame']}"
    u, v = image["marker_px"]
    assert elements.text["camera-note"] == f"front: marker at ({u:.1f}, {v:.1f}) px"
    assert view.frames_encoded >= 1
    assert console_lines(log) == []
