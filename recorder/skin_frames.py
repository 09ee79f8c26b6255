"""The raw skin frames on MCAP: protobuf ``touch_emotion.SkinFrames``, written and read here.

Compact binary, its schema published in the MCAP schema record as a FileDescriptorSet: blocks of
up to 50 consecutive frames (1 s) of one part, values as uint8 when that is lossless, else float32
LE; a flagged frame is a block of one (docs/recording.md). ``encode_frames`` and ``decode_frames``
are each other's inverse.
"""

from __future__ import annotations

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from perception.events import SkinFrame

ENCODING_FLOAT32_LE = 0
ENCODING_UINT8 = 1
#: A block holds at most this many consecutive frames of one part, spanning at most BLOCK_MAX_SPAN_S.
BLOCK_MAX_FRAMES = 50
BLOCK_MAX_SPAN_S = 1.0

SKIN_FRAMES_PROTO = """\
syntax = "proto3";
package touch_emotion;
// A block of consecutive frames of one iCub skin part, as received (*_comp port vectors).
// MCAP log_time = t of the first frame (ns); a block spans at most 50 frames and 1 s.
message SkinFrames {
  enum Encoding { FLOAT32_LE = 0; UINT8 = 1; }
  string part = 1;                // skin part name, e.g. "left_upper_arm"
  repeated int64 seq = 2;         // per frame: source sequence number (Rerun `frame` timeline)
  repeated double t = 3;          // per frame: source time, s
  repeated double t_receive = 4;  // per frame: receive time, s since the Unix epoch
  Encoding encoding = 5;          // UINT8 when every value is an integer in 0..255 (lossless), else FLOAT32_LE
  uint32 count = 6;               // values per frame (as received)
  bytes values = 7;               // frames x count values, row-major, little-endian
  string flag = 8;                // empty for good frames; else the block is one frame the recorder flagged, and why
}
"""


def _skin_frames_file() -> descriptor_pb2.FileDescriptorProto:
    f = descriptor_pb2.FileDescriptorProto(
        name="touch_emotion/skin_frames.proto", package="touch_emotion", syntax="proto3"
    )
    m = f.message_type.add(name="SkinFrames")
    enum = m.enum_type.add(name="Encoding")
    enum.value.add(name="FLOAT32_LE", number=ENCODING_FLOAT32_LE)
    enum.value.add(name="UINT8", number=ENCODING_UINT8)
    F = descriptor_pb2.FieldDescriptorProto
    spec = [
        ("part", 1, F.TYPE_STRING, F.LABEL_OPTIONAL, None),
        ("seq", 2, F.TYPE_INT64, F.LABEL_REPEATED, None),
        ("t", 3, F.TYPE_DOUBLE, F.LABEL_REPEATED, None),
        ("t_receive", 4, F.TYPE_DOUBLE, F.LABEL_REPEATED, None),
        ("encoding", 5, F.TYPE_ENUM, F.LABEL_OPTIONAL, ".touch_emotion.SkinFrames.Encoding"),
        ("count", 6, F.TYPE_UINT32, F.LABEL_OPTIONAL, None),
        ("values", 7, F.TYPE_BYTES, F.LABEL_OPTIONAL, None),
        ("flag", 8, F.TYPE_STRING, F.LABEL_OPTIONAL, None),
    ]
    for name, number, typ, label, type_name in spec:
        fld = m.field.add(name=name, number=number, type=typ, label=label)
        if type_name:
            fld.type_name = type_name
    return f


_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_skin_frames_file())
SkinFramesMessage = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("touch_emotion.SkinFrames"))
SKIN_FRAMES_SCHEMA_NAME = "touch_emotion.SkinFrames"


def skin_frames_descriptor_set() -> bytes:
    """The FileDescriptorSet of ``touch_emotion.SkinFrames`` (the MCAP schema data)."""
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(_skin_frames_file())
    return fds.SerializeToString()


def encode_frames(
    part: str, seq: np.ndarray, t: np.ndarray, t_receive: np.ndarray, values: np.ndarray, flag: str = ""
) -> bytes:
    """Serialise a block: ``values`` (frames, count) float32 as received, per-frame ``seq``/``t``/``t_receive``."""
    with np.errstate(invalid="ignore"):  # NaN/inf/out-of-range frames are kept as float32 below
        u8 = values.astype(np.uint8)
    if values.size and np.equal(u8, values).all():
        enc, payload = ENCODING_UINT8, u8.tobytes()
    else:
        enc, payload = ENCODING_FLOAT32_LE, values.astype("<f4", copy=False).tobytes()
    msg = SkinFramesMessage(
        part=str(part),
        seq=seq.tolist(),
        t=t.tolist(),
        t_receive=t_receive.tolist(),
        encoding=enc,
        count=int(values.shape[1]) if values.ndim == 2 else 0,
        values=payload,
        flag=flag,
    )
    return msg.SerializeToString()


def decode_frames(data: bytes) -> tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]:
    """Inverse of :func:`encode_frames`: part, seq (N,), t (N,), t_receive (N,), values (N, count) float32, flag."""
    msg = SkinFramesMessage.FromString(data)
    n = len(msg.seq)
    dtype = np.uint8 if msg.encoding == ENCODING_UINT8 else np.dtype("<f4")
    values = np.frombuffer(msg.values, dtype).astype(np.float32).reshape(n, msg.count)
    values.setflags(write=False)
    return (
        msg.part,
        np.array(msg.seq, np.int64),
        np.array(msg.t, np.float64),
        np.array(msg.t_receive, np.float64),
        values,
        msg.flag,
    )


def frames_of_block(
    part: str, seq: np.ndarray, t: np.ndarray, t_receive: np.ndarray, values: np.ndarray
) -> list[SkinFrame]:
    """The SkinFrames of a decoded block (values are read-only views of the block)."""
    return [
        SkinFrame(part=part, seq=int(seq[i]), t=float(t[i]), t_receive=float(t_receive[i]), values=values[i])
        for i in range(len(seq))
    ]
