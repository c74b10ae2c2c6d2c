"""MCAP logs (runtime/log.py): schemas, round trip, crash safety, damage, helpers."""

import json
import math
import os
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
import tomllib

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from usvgnc.errors import ConfigError
from usvgnc.paths.core import Path
from usvgnc.runtime import topics
from usvgnc.runtime.log import (
    CHANNELS_METADATA,
    MAX_PATH_SAMPLES,
    LogWriter,
    path_message,
    path_of_message,
    read_log,
    scenario_toml,
)
from usvgnc.sim.scenario import parse_scenario

T0_NS = 1_700_000_000_000_000_000


def sample(topic, t=0.0, k=0):
    """A message of ``topic`` whose values depend on ``t`` and ``k`` (every field)."""
    values = {
        "/meta": {"version": "0.1.0", "source": "run", "law": "lapierre", "plant": "charlie",
                  "rate_hz": 10.0, "origin_lat_deg": 44.4, "origin_lon_deg": None,
                  "start_unix_s": 1.7e9, "config": '[link]\nmavlink = "udpin:0.0.0.0:14550"\n'},
        "/path": {"s": [0.0, 1.5, 3.0], "x": [0.0, 1.5, 3.0], "y": [0.0, 0.0, 0.0],
                  "psi_f": [0.0, 0.0, 0.0], "c_c": [0.0, 0.0, 0.0], "closed": False,
                  "length_m": 3.0},
        "/navigation": {"x": 1.25 + k, "y": -3.5, "psi": math.pi, "u": 1.0, "r": -0.01,
                        "vx": 0.9, "vy": np.float64(0.1), "current_n": 0.0,
                        "current_e": 0.0, "lat_deg": 44.40001, "lon_deg": None,
                        "fix_age_s": 0.2, "source": "mavlink"},
        "/guidance": {"s": 10.0 + k, "s_dot": 1.0, "s1": 0.1, "y1": -2.0 + 0.001 * k,
                      "beta": 0.01, "phi": 0.5, "c_c": 0.0, "psi_f": 0.0, "x_p": 10.0,
                      "y_p": 0.0, "u_ref": 1.0, "r_ref": 0.02, "mode": 0,
                      "leg": np.int64(1), "direction": -1},
        "/command": {"vx": 1.0, "yaw_rate": 0.02, "sent": k % 2 == 0,
                     "reason": "guided" if k % 2 == 0 else "not in GUIDED"},
        "/vehicle": {"x": 1.0, "y": 2.0, "psi": 0.3, "u": 1.0, "v": 0.0, "r": 0.0,
                     "n": 0.9, "delta": -0.1},
        "/event": {"kind": "link", "detail": f"heartbeat {k} \u00e9\"\\"},
        "/timing": {"latency_s": 0.001, "period_s": 0.1, "missed": k // 10, "p50_s": 0.001,
                    "p99_s": 0.002},
    }[topic]
    return {"t": t, **values}


def plain(msg):
    """``msg`` as JSON would give it back (numpy scalars as Python numbers)."""
    return json.loads(json.dumps(msg, default=lambda v: v.item()))


# ------------------------------------------------------------------ schemas
@pytest.mark.parametrize("topic", list(topics.TOPICS))
def test_each_schema_is_a_valid_json_schema_of_the_topic_fields(topic):
    schema = topics.json_schema(topic)
    jsonschema.Draft202012Validator.check_schema(schema)
    assert set(schema["properties"]) == set(topics.TOPICS[topic])
    jsonschema.validate(plain(sample(topic)), schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**plain(sample(topic)), "extra": 1}, schema)


def test_file_has_one_jsonschema_channel_per_topic(tmp_path):
    file = tmp_path / "a.mcap"
    with LogWriter(file) as log:
        log.write("/event", sample("/event"))
    with open(file, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    by_topic = {c.topic: c for c in summary.channels.values()}
    assert set(by_topic) == set(topics.TOPICS)
    for topic, channel in by_topic.items():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "json"
        assert schema.encoding == "jsonschema"
        assert json.loads(schema.data) == topics.json_schema(topic)
    assert metadata[CHANNELS_METADATA] == {c.topic: str(c.id) for c in by_topic.values()}


# ------------------------------------------------------------------ round trip
def test_round_trip_of_every_topic(tmp_path):
    file = tmp_path / "run.mcap"
    written = {topic: [] for topic in topics.TOPICS}
    with LogWriter(file, flush_s=0.05) as log:
        for k in range(30):
            for topic in topics.TOPICS:
                msg = sample(topic, 0.1 * k, k)
                log.write(topic, msg, T0_NS + k * 100_000_000)
                written[topic].append(plain(msg))
        assert log.counts == {topic: 30 for topic in topics.TOPICS}
    data = read_log(file)
    assert data.complete and not data.problems()
    assert data.expected_messages == 30 * len(topics.TOPICS)
    for topic in topics.TOPICS:
        assert data[topic] == written[topic]
        assert data.log_time_ns[topic] == [T0_NS + k * 100_000_000 for k in range(30)]
    # The mcap library reads the same messages; each validates against its channel's schema.
    validators = {}
    with open(file, "rb") as f:
        seen = 0
        for schema, channel, message in make_reader(f).iter_messages():
            validator = validators.setdefault(channel.topic, jsonschema.Draft202012Validator(
                json.loads(schema.data)))
            validator.validate(json.loads(message.data))
            seen += 1
    assert seen == 30 * len(topics.TOPICS)
    frame = data.frame("/guidance")
    assert list(frame.columns) == [*topics.TOPICS["/guidance"], "log_time_ns"]
    assert frame["s"].tolist() == [10.0 + k for k in range(30)]


@pytest.mark.parametrize(("topic", "change", "match"), [
    ("/nav", {}, "unknown topic"),
    ("/event", {"extra": 1}, "unexpected"),
    ("/event", {"kind": None}, r"/event.kind: expected a finite string"),
    ("/navigation", {"x": float("nan")}, r"/navigation.x: expected a finite number"),
    ("/navigation", {"x": "1.0"}, r"/navigation.x"),
    ("/navigation", {"x": True}, r"/navigation.x"),
    ("/navigation", {"x": None}, r"/navigation.x"),
    ("/guidance", {"mode": 1.0}, r"/guidance.mode: expected a finite integer"),
    ("/command", {"sent": 1}, r"/command.sent: expected a finite boolean"),
    ("/path", {"x": [0.0, float("inf"), 1.0]}, r"/path.x"),
])
def test_write_refuses_a_message_off_the_contract(tmp_path, topic, change, match):
    with LogWriter(tmp_path / "a.mcap", flush_s=None) as log:
        base = sample(topic) if topic in topics.TOPICS else {"t": 0.0}
        with pytest.raises(ValueError, match=match):
            log.write(topic, {**base, **change})
        missing = sample("/event")
        del missing["detail"]
        with pytest.raises(ValueError, match="missing"):
            log.write("/event", missing)
    with pytest.raises(ValueError, match="closed"):
        log.write("/event", sample("/event"))
    assert read_log(tmp_path / "a.mcap").message_count == 0


def test_concurrent_writers_lose_nothing(tmp_path):
    file = tmp_path / "a.mcap"
    with LogWriter(file, flush_s=0.01) as log:
        def loop(kind):
            for k in range(400):
                log.write("/event", {"t": float(k), "kind": kind, "detail": str(k)})

        threads = [threading.Thread(target=loop, args=(kind,)) for kind in ("link", "nmea")]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    events = read_log(file)["/event"]
    assert len(events) == 800
    for kind in ("link", "nmea"):
        assert [int(e["detail"]) for e in events if e["kind"] == kind] == list(range(400))


def test_a_message_reaches_the_file_within_flush_s_without_further_writes(tmp_path):
    file = tmp_path / "a.mcap"
    with LogWriter(file, flush_s=0.2) as log:
        log.write("/event", sample("/event"))
        snapshot = tmp_path / "copy.mcap"
        deadline = time.monotonic() + 5.0
        while True:   # the copy of a file being written
            shutil.copyfile(file, snapshot)
            got = read_log(snapshot)
            if got["/event"] or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        elapsed = 5.0 - (deadline - time.monotonic())
    assert got["/event"] == [plain(sample("/event"))]
    assert not got.complete and got.truncated_bytes == 0 and got.damaged_records == 0
    assert elapsed < 2.0   # 0.2 s nominal; generous on a loaded machine


# ------------------------------------------------------------------ crash safety
def _chunked_log(file, n_chunks=12, per_chunk=10):
    """A log of ``/guidance`` messages, one chunk per ``per_chunk`` messages (as one
    second at 10 Hz with ``flush_s = 1``): returns the written messages and, per flush,
    ``(file size, messages on disk)``, while the writer is still open."""
    log = LogWriter(file, flush_s=None)
    written, marks = [], [(os.path.getsize(file), 0)]
    for k in range(n_chunks * per_chunk):
        msg = sample("/guidance", 0.1 * k, k)
        log.write("/guidance", msg, T0_NS + k)
        written.append(plain(msg))
        if (k + 1) % per_chunk == 0:
            log.flush()
            marks.append((os.path.getsize(file), k + 1))
    return log, written, marks


def test_a_file_cut_anywhere_gives_every_complete_chunk(tmp_path):
    file = tmp_path / "live.mcap"
    log, written, marks = _chunked_log(file)
    data = file.read_bytes()   # the file being written: no summary, no footer
    log.close()
    rng = np.random.default_rng(7)
    cuts = sorted({*rng.integers(9, len(data), 60).tolist(), *(m for m, _ in marks),
                   len(data) - 1})
    cut_file = tmp_path / "cut.mcap"
    for cut in cuts:
        cut_file.write_bytes(data[:cut])
        got = read_log(cut_file)
        size_before, n_before = max((m for m in marks if m[0] <= cut), default=(8, 0))
        n_after = next((n for size, n in marks if size > cut), n_before)
        msgs = got["/guidance"]
        assert msgs == written[:len(msgs)], cut   # in order, none altered
        assert n_before <= len(msgs) <= n_after, cut
        if cut == size_before:
            assert len(msgs) == n_before and got.truncated_bytes == 0
        assert got.damaged_records == 0 and got.invalid_messages == 0, got.damaged
        assert not got.complete
        assert got.truncated_bytes <= cut - size_before
    assert read_log(file).complete and len(read_log(file)["/guidance"]) == len(written)


_CHILD = """
import sys, time
from usvgnc.runtime.log import LogWriter
log = LogWriter(sys.argv[1], flush_s=1.0)
t0 = time.monotonic()
k = 0
while True:
    t = time.monotonic() - t0
    log.write("/event", {"t": t, "kind": "link", "detail": str(k)})
    print(k, t, flush=True)
    k += 1
    time.sleep(max(0.0, t0 + 0.1 * k - time.monotonic()))
"""


def test_kill_9_while_writing_at_10_hz_loses_at_most_the_last_second(tmp_path):
    file = tmp_path / "killed.mcap"
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(file)],
                             stdout=subprocess.PIPE, text=True)
    printed = []
    try:
        for line in child.stdout:
            k, t = line.split()
            printed.append((int(k), float(t)))
            if float(t) >= 3.0:
                break
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
        child.stdout.close()
    assert printed and printed[-1][1] >= 3.0
    got = read_log(file)
    events = got["/event"]
    assert not got.complete and got.damaged_records == 0 and got.invalid_messages == 0
    assert [int(e["detail"]) for e in events] == list(range(len(events)))
    t_last_written = printed[-1][1]
    lost = [t for k, t in printed if k >= len(events)]
    # what is lost was written in the last flush_s (plus scheduling slack of a busy machine)
    assert not lost or min(lost) > t_last_written - 1.0 - 0.35
    assert len(events) >= 15


# ------------------------------------------------------------------ damage
def _records(data):
    """``(offset, opcode, length)`` of each top-level record (an independent walk)."""
    out, off = [], 8
    while off + 9 <= len(data):
        opcode, length = data[off], struct.unpack_from("<Q", data, off + 1)[0]
        out.append((off, opcode, length))
        if opcode == 0x02:
            break
        off += 9 + length
    return out


def test_a_damaged_chunk_is_skipped_and_counted_the_rest_is_read(tmp_path):
    file = tmp_path / "a.mcap"
    log, written, _ = _chunked_log(file)
    log.close()
    data = bytearray(file.read_bytes())
    chunks = [(off, length) for off, op, length in _records(bytes(data)) if op == 0x06]
    assert len(chunks) == 12
    off, length = chunks[6]
    data[off + 9 + length // 2] ^= 0x5A
    (tmp_path / "bad.mcap").write_bytes(bytes(data))
    got = read_log(tmp_path / "bad.mcap")
    assert got.damaged_records == 1 and "CHUNK" in got.damaged[0]
    assert got["/guidance"] == written[:60] + written[70:]
    assert got.complete
    assert any("damaged" in p for p in got.problems())
    assert any("statistics count 120" in p for p in got.problems())
    # a chunk length field hit: the reader finds the next chunk
    data = bytearray(file.read_bytes())
    off, _ = chunks[3]
    data[off + 8] ^= 0x40
    (tmp_path / "bad2.mcap").write_bytes(bytes(data))
    got = read_log(tmp_path / "bad2.mcap")
    assert got.damaged_records == 1
    assert got["/guidance"] == written[:30] + written[40:]


def test_the_first_chunk_damaged_in_a_file_cut_short_keeps_the_later_messages(tmp_path):
    """The first chunk holds the channel definitions; the metadata record names them."""
    file = tmp_path / "a.mcap"
    log, written, marks = _chunked_log(file, n_chunks=4)
    data = bytearray(file.read_bytes())
    log.close()
    off, _op, length = next(r for r in _records(bytes(data)) if r[1] == 0x06)
    data[off + 9 + length - 5] ^= 0xFF
    (tmp_path / "bad.mcap").write_bytes(bytes(data[:marks[-1][0] - 3]))
    got = read_log(tmp_path / "bad.mcap")
    assert got.damaged_records == 1 and not got.complete
    assert got["/guidance"][:20] == written[10:30]


def test_a_corrupted_byte_anywhere_is_reported_or_changes_nothing(tmp_path):
    file = tmp_path / "a.mcap"
    log, written, _ = _chunked_log(file, n_chunks=6)
    log.close()
    clean = file.read_bytes()
    rng = np.random.default_rng(11)
    bad = tmp_path / "bad.mcap"
    for pos in rng.integers(8, len(clean) - 8, 40).tolist():
        data = bytearray(clean)
        data[pos] ^= 1 << int(rng.integers(0, 8))
        bad.write_bytes(bytes(data))
        got = read_log(bad)
        if got["/guidance"] != written:
            assert got.problems(), pos


@pytest.mark.parametrize(("content", "match"), [
    (None, "no such file"),
    (b"", r"not an MCAP file \(empty\)"),
    (b"t,x,y\n0,1,2\n", "not an MCAP file"),
])
def test_not_an_mcap_file_is_one_config_error_line(tmp_path, content, match):
    file = tmp_path / "x.mcap"
    if content is not None:
        file.write_bytes(content)
    with pytest.raises(ConfigError, match=match) as info:
        read_log(file)
    assert str(file) in str(info.value) and "\n" not in str(info.value)


def test_writer_refuses_a_file_it_cannot_create(tmp_path):
    with pytest.raises(ConfigError, match="cannot create the MCAP log"):
        LogWriter(tmp_path / "no" / "such" / "dir.mcap")
    (tmp_path / "a.mcap").write_bytes(b"old")
    with pytest.raises(ConfigError, match="cannot create"):
        LogWriter(tmp_path / "a.mcap", overwrite=False)


# ------------------------------------------------------------------ helpers
def test_path_message_keeps_endpoints_and_caps_the_samples():
    n = 25_001
    s = np.linspace(0.0, 2500.0, n)
    path = Path(s, s, np.sin(s / 100.0), np.full(n, 3.5), np.zeros(n))
    msg = path_message(path, 2.5)
    topics.check_message("/path", msg)
    assert len(msg["s"]) == MAX_PATH_SAMPLES
    assert msg["s"][0] == 0.0 and msg["s"][-1] == path.length
    assert msg["x"][-1] == path.arrays.x[-1] and msg["length_m"] == path.length
    assert all(-math.pi < p <= math.pi for p in msg["psi_f"])
    back = path_of_message(msg)
    assert back.length == pytest.approx(path.length)
    small = Path.from_points([[0, 0], [10, 0], [10, 10]])
    assert path_message(small)["x"] == small.arrays.x.tolist()


def test_scenario_toml_reads_back_as_the_same_scenario(tmp_path):
    data = {"path": {"kind": "line", "points": [[0, 0], [400, 0]]},
            "initial": {"y": -30.0}, "geo": {"origin": [44.4, 8.93]},
            "navigation": {"mode": "ekf", "gps_outage": [{"start": 10, "end": 20}]},
            "current": {"north": 0.1}}
    sc = parse_scenario(data)
    text = scenario_toml(sc)
    assert parse_scenario(tomllib.loads(text)) == sc
    file = tmp_path / "s.toml"
    file.write_text('[path]\nkind = "bell"\n# my comment\n')
    from_file = parse_scenario(tomllib.loads(file.read_text()), str(file))
    assert scenario_toml(from_file, str(file)).endswith(file.read_text())
    changed = parse_scenario({"path": {"kind": "bell"}, "guidance": {"k1": 0.5}})
    assert "my comment" not in scenario_toml(changed, str(file))


def test_an_unchunked_file_of_another_writer_is_read_and_its_other_topics_counted(tmp_path):
    from mcap.writer import Writer

    file = tmp_path / "other.mcap"
    with open(file, "wb") as f:
        w = Writer(f, use_chunking=False)
        w.start()
        schema = w.register_schema("e", "jsonschema", json.dumps(
            topics.json_schema("/event")).encode())
        event = w.register_channel("/event", "json", schema)
        camera = w.register_channel("/camera", "cdr", 0)
        w.add_message(event, 5, json.dumps(sample("/event")).encode(), 5)
        w.add_message(camera, 6, b"\x00\x01", 6)
        w.add_message(event, 7, b'{"t": 1.0, "kind": "link"}', 7)
        w.finish()
    got = read_log(file)
    assert got["/event"] == [plain(sample("/event"))] and got.log_time_ns["/event"] == [5]
    assert got.other_topics == {"/camera": 1}
    assert got.invalid_messages == 1 and "missing ['detail']" in got.invalid[0]
    assert got.complete and got.damaged_records == 0
