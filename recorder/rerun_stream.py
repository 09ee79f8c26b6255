"""The Rerun stream plumbing under ``rerun_sink``: how rows reach the ``.rrd`` file and a live viewer.

``rerun_sink.RerunSink`` decides *what* each event looks like (entities, archetypes); this module
owns *how* it is sent:

* ``RowLogger``: the one place that logs prebuilt rows. It uses the SDK's private entry point
  ``rerun_bindings.log_arrow_msg`` (what ``RecordingStream.log`` calls after its Python-side
  conversion, ~35 us less per call), probed once at open (``probe_fast_log``: one row logged to a
  memory recording and read back). The path used is recorded in ``session.json``
  (``recorder.rerun_log_path``) and every per-call fall back to ``rec.log`` is counted
  (``segments[].rerun_fast_log_fallbacks``), so a changed private API shows in the data instead of
  silently costing latency.
* ``tensor_column``: one ``Tensor`` per frame of a block as a single Arrow column
  (``rr.Tensor.columns`` cannot batch).
* ``ViewerRelay``: a second stream (same recording id) to a live viewer, fed by a worker thread
  through a bounded queue that drops (and counts) when the viewer is down or slow.
* ``flush_file``: a flush of the file that sees a full disk (``OSError(ENOSPC)``) within half a
  second instead of waiting out the SDK's timeout.
* ``finalize_rrd``: compaction of the closed file (``rerun rrd optimize``), which adds the footer
  the stream is written without (``WRITE_FOOTER``).

A skin frame's path: ``SessionRecorder._on_frame`` -> ``blocks.FrameBlock`` (per part) ->
``RerunSink.frame_pieces`` (three sends: heat map, raw tensor, activation) -> ``rec.send_columns``
here, spread over the following frames by the recorder (``SessionRecorder._run_deferred``).
"""

from __future__ import annotations

import errno
import os
import queue
import threading
import time
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable
import functools
import signal
import subprocess
import tempfile

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.components as rrc
import rerun.encodings as rre
import rerun_bindings

from perception.jsonfile import replace_atomic, temporary_name

from rerun.chunk import RrdReader

from . import rerun_rows as R

APPLICATION_ID = "touch_emotion"
#: The file sink keeps a manifest entry per chunk in memory for the footer (measured ~12 KB per
#: chunk here: ~45 MB per 90 s of a touched whole-body session), so the stream is written without
#: one and ``finalize_rrd`` adds it at close by compacting the file.
WRITE_FOOTER = False
#: Compact (and so add the footer to) a closed .rrd up to this size; larger ones stay as streamed.
OPTIMIZE_MAX_BYTES = 256 * 1024 * 1024
#: The rerun-sdk version whose private ``log_arrow_msg`` the fast path was written against (pinned
#: in pyproject.toml); tests fail if the fast path is not taken under it.
PINNED_RERUN = "0.41.0"

#: The SDK's own entry point under ``RecordingStream.log``; None when this SDK has none.
_LOG_ARROW_MSG = getattr(rerun_bindings, "log_arrow_msg", None)

FAST_PATH = "rerun_bindings.log_arrow_msg"
SDK_PATH = "RecordingStream.log"


def probe_fast_log() -> tuple[str, str]:
    """Which path logs prebuilt rows in this process: ``(FAST_PATH | SDK_PATH, why)``.

    Logs one ``Scalars`` row through ``log_arrow_msg`` into a memory recording and reads it back;
    any difference (missing function, changed signature, row not arriving) selects the SDK's path.
    """
    if _LOG_ARROW_MSG is None:
        return SDK_PATH, "rerun_bindings has no log_arrow_msg"
    try:
        rec = rr.RecordingStream(APPLICATION_ID + "_probe", recording_id="probe", send_properties=False)
        mem = rec.memory_recording()
        rows = R.sdk_rows(rr.Scalars(0.625))
        rec.set_time("frame", sequence=7)
        _LOG_ARROW_MSG(
            "/probe", components={r.descriptor: r.array for r in rows}, static_=False, recording=rec.to_native()
        )
        rec.flush(timeout_sec=5.0)
        data = mem.drain_as_bytes()
        fd, name = tempfile.mkstemp(suffix=".rrd")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            got = [
                c.to_record_batch().to_pydict()
                for c in RrdReader(name).stream().to_chunks()
                if c.entity_path == "/probe"
            ]
        finally:
            os.unlink(name)
        if len(got) == 1 and got[0].get("frame") == [7] and got[0].get("Scalars:scalars") == [[0.625]]:
            return FAST_PATH, "probed: one row logged and read back"
        return SDK_PATH, f"probe row did not read back as logged ({got!r:.120})"
    except Exception as e:  # any change of the private API: the public path it is
        return SDK_PATH, f"probe failed: {type(e).__name__}: {e}"


class RowLogger:
    """Logs prebuilt rows (``rerun_rows.Row``) of one entity, through the probed path.

    Args:
        path: ``FAST_PATH`` or ``SDK_PATH`` (from ``probe_fast_log``).
    """

    def __init__(self, path: str):
        self.path = path
        self.fallbacks = 0  # fast-path calls that raised and went through rec.log instead

    def __call__(self, rec: rr.RecordingStream, native: Any, entity: str, rows: list[Any]) -> None:
        if native is not None and _LOG_ARROW_MSG is not None:  # native: only on the fast path, which has it
            try:
                _LOG_ARROW_MSG(
                    entity, components={r.descriptor: r.array for r in rows}, static_=False, recording=native
                )
                return
            except Exception:  # let the SDK's own path log it (or report why not)
                self.fallbacks += 1
        rec.log(entity, rows)

    def native(self, rec: rr.RecordingStream) -> Any:
        """The native recording handle the fast path needs (None on the SDK path)."""
        return rec.to_native() if self.path == FAST_PATH else None


# --- batched tensors (one Arrow column per frame block) ----------------------------------------------------------------------------
_UNION_CODE = {np.dtype(np.uint8): 1, np.dtype(np.float32): 10}


class ArrowBatch:
    def __init__(self, arr: pa.Array):
        self._arr = arr

    def as_arrow_array(self) -> pa.Array:
        return self._arr


@lru_cache(maxsize=64)
def _tensor_type(dtype: np.dtype, shape: tuple[int, ...], dim_names: tuple[str, ...]) -> pa.DataType:
    """The Arrow TensorData struct type the SDK produces (built once per dtype and shape)."""
    proto = rrc.TensorDataBatch(rre.TensorData(array=np.zeros(shape, dtype), dim_names=list(dim_names)))
    return proto.as_arrow_array().type


@lru_cache(maxsize=64)
def _tensor_parts(
    dtype: np.dtype, shape: tuple[int, ...], dim_names: tuple[str, ...], n: int
) -> tuple[pa.DataType, pa.Array, pa.Array, list[pa.Array], pa.Buffer, pa.Buffer, np.ndarray]:
    """Everything of an n-row tensor column that does not depend on the values (cached: n is
    nearly always the block size)."""
    st = _tensor_type(dtype, shape, dim_names)
    ut = st.field("buffer").type
    per = int(np.prod(shape))
    offsets = np.arange(0, (n + 1) * len(shape), len(shape), dtype=np.int32)
    shape_arr = pa.ListArray.from_arrays(
        offsets, pa.array(np.tile(np.array(shape, np.uint64), n), pa.uint64()), type=st.field("shape").type
    )
    names_arr = pa.ListArray.from_arrays(
        offsets, pa.array(list(dim_names) * n, pa.string()), type=st.field("names").type
    )
    empties = [pa.array([], ut.field(i).type) for i in range(ut.num_fields)]
    code = _UNION_CODE[np.dtype(dtype)]
    type_ids = pa.py_buffer(np.full(n, code, np.int8))
    value_offsets = pa.py_buffer(np.arange(n, dtype=np.int32))
    list_offsets = np.arange(0, (n + 1) * per, per, dtype=np.int32)
    return st, shape_arr, names_arr, empties, type_ids, value_offsets, list_offsets


def tensor_column(batch: np.ndarray, dim_names: tuple[str, ...]) -> rr.ComponentColumn:
    """One ``Tensor`` per row of ``batch`` (N, *shape), built as an Arrow column.

    ``rr.Tensor.columns`` cannot batch tensors (rerun-io/rerun#8361), so the TensorData struct column
    is assembled directly with the exact union type the SDK itself produces.
    """
    n, shape = batch.shape[0], tuple(batch.shape[1:])
    code = _UNION_CODE[batch.dtype]
    st, shape_arr, names_arr, empties, type_ids, value_offsets, list_offsets = _tensor_parts(
        batch.dtype, shape, tuple(dim_names), n
    )
    ut = st.field("buffer").type
    children = list(empties)
    children[code] = pa.ListArray.from_arrays(list_offsets, pa.array(batch.reshape(-1)), type=ut.field(code).type)
    buf = pa.Array.from_buffers(ut, n, [None, type_ids, value_offsets], children=children)
    data = pa.StructArray.from_arrays([shape_arr, names_arr, buf], fields=list(st))
    return rr.ComponentColumn(rr.Tensor.descriptor_data(), ArrowBatch(data))


#: A flush of the .rrd waits in slices of this many seconds, looking between them whether the file's
#: disk is full (``flush_file``); only how soon a full disk is seen depends on it, never the outcome.
_FLUSH_SLICE_S = 0.5


def _disk_full(path: Path) -> bool:
    """True when the file system holding ``path`` has not one free block left (for this user: root
    may use the blocks reserved for it). A write that runs out of space fills it to the last block
    before failing, so a writer stopped by a full disk leaves it at zero."""
    try:
        st = os.statvfs(path.parent)
    except OSError:
        return False
    return (st.f_bfree if os.geteuid() == 0 else st.f_bavail) == 0


def flush_file(rec: rr.RecordingStream, path: Path, timeout_s: float) -> None:
    """``rec.flush`` waiting at most ``timeout_s`` in all; ``OSError(ENOSPC)`` as soon as the
    .rrd's disk (``path``) is found full while it waits. The SDK's file writer stops at a full disk, and a
    flush of its sink then waits out its whole timeout (rerun-sdk 0.41) and raises a bare
    ``RuntimeError``: 30 s at the next trial's checkpoint and 60 s more at close, before the
    MCAP side reported the full disk (a loaded machine, where the SDK's writer thread is the
    first to reach the end of the disk)."""
    waited = 0.0
    while True:
        step = min(_FLUSH_SLICE_S, timeout_s - waited)
        try:
            rec.flush(timeout_sec=step)
            return
        except RuntimeError:
            waited += step
            if _disk_full(path):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path)) from None
            if waited >= timeout_s:
                raise


class ViewerRelay:
    """A second stream (same recording id) to a live viewer, driven by a worker thread.

    ``submit`` never blocks: when the queue is full (viewer down or slow) the call is dropped and
    counted. The file stream is unaffected either way.
    """

    def __init__(self, recording_id: str, viewer: str, blueprint: Any, batcher: Any, max_pending: int = 256):
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, batcher_config=batcher)
        if viewer.startswith("serve:"):
            port = int(viewer.split(":", 1)[1])
            self.sink: rr.GrpcServerSink | rr.GrpcSink = rr.GrpcServerSink(
                bind_ip="127.0.0.1", port=port, server_memory_limit="512MiB"
            )
        else:
            self.sink = rr.GrpcSink(viewer)
        self.rec.set_sinks(self.sink, default_blueprint=blueprint)
        self.dropped = 0
        self._q: queue.Queue = queue.Queue(maxsize=max_pending)
        self._thread = threading.Thread(target=self._run, name="rerun-viewer-relay", daemon=True)
        self._thread.start()

    def submit(self, fn: Callable[[rr.RecordingStream], None]) -> None:
        try:
            self._q.put_nowait(fn)
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while True:
            fn = self._q.get()
            if fn is None:
                break
            try:
                fn(self.rec)
            except Exception:  # a viewer problem must never reach the recording
                self.dropped += 1

    def close(self) -> None:
        # hand the shutdown to the worker; a dead viewer can take seconds to give up, so do not wait
        try:
            self._q.put_nowait(None)
        except queue.Full:
            pass
        threading.Thread(target=self._disconnect, daemon=True).start()

    def _disconnect(self) -> None:
        self._thread.join(timeout=10.0)
        try:
            self.rec.disconnect()
        except Exception:
            pass


def _die_with_parent(parent: int) -> None:
    """In a child before exec: SIGKILL it when the parent dies (Linux prctl PR_SET_PDEATHSIG)."""
    try:
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except Exception:  # not Linux: the child may outlive a killed parent, as before
        return
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)


def finalize_rrd(
    path: Path,
    max_bytes: int = OPTIMIZE_MAX_BYTES,
    timeout_s: float = 600.0,
    cancelled: Callable[[], bool] | None = None,
) -> bool:
    """Compact a closed ``.rrd`` with ``rerun rrd optimize`` (fewer, larger chunks and a footer).

    About 45 % smaller, but it costs time: ~50 s for a 190 MB file (a 20-minute whole-body
    session) on a loaded 2-core machine. ``cancelled`` is polled while it runs: when it returns
    True the compaction stops and the streamed file stays. Returns True when the file was
    replaced; on any failure (too large, tool error, timeout, full disk, cancelled) the streamed
    file stays as it is, which every reader and the viewer still open.
    """
    try:
        if not path.exists() or path.stat().st_size > max_bytes:
            return False
        import rerun_cli

        binary = Path(rerun_cli.__file__).with_name("rerun")
        tmp = temporary_name(path)
        # own session: a Ctrl-C at the terminal does not cut it short; parent-death signal: it
        # does not outlive a killed recorder (whose next open removes the temporary file)
        proc = subprocess.Popen(
            [str(binary), "rrd", "optimize", str(path), "-o", str(tmp)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
            preexec_fn=functools.partial(_die_with_parent, os.getpid()),
        )
        deadline = time.monotonic() + timeout_s
        ok = None
        while ok is None:
            try:
                ok = proc.wait(timeout=0.2) == 0
            except subprocess.TimeoutExpired:
                if time.monotonic() > deadline or (cancelled is not None and cancelled()):
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
                    ok = False
        if ok and tmp.exists() and tmp.stat().st_size > 0:
            replace_atomic(tmp, path)
            return True
        tmp.unlink(missing_ok=True)
    except Exception:  # compaction is an optimisation; the streamed file is complete without it
        pass
    return False
