from __future__ import annotations

import numpy as np
import pytest

from pickeval.schemas.images import (
    AUTO,
    AUTO_CODECS,
    CODECS,
    ImageCodecError,
    blob_codec,
    codecs_label,
    decode_image,
    encode_image,
    scene_codecs,
)

RNG = np.random.default_rng(7)
H, W = 48, 61  # odd width: no accidental alignment


def _rgb() -> np.ndarray:
    return RNG.integers(0, 256, (H, W, 3), dtype=np.uint8)


def _depth() -> np.ndarray:
    depth = (800 + RNG.normal(0, 3, (H, W))).astype(np.uint16)
    depth[RNG.random((H, W)) < 0.05] = 0  # holes
    depth[0, 0] = 65535  # the full range survives
    return depth


def _instances() -> np.ndarray:
    ids = np.zeros((H, W), np.uint16)
    ids[10:30, 5:40] = 3
    ids[20:45, 30:60] = 40000
    return ids


def _metres() -> np.ndarray:
    metres = RNG.random((H, W)).astype(np.float32)
    metres[0, :3] = (np.nan, np.inf, -0.0)
    return metres


ARRAYS = {"rgb": _rgb, "depth": _depth, "instances": _instances, "float32": _metres}


@pytest.mark.parametrize("codec", CODECS)
@pytest.mark.parametrize("kind", ARRAYS)
def test_round_trip_is_lossless(codec: str, kind: str) -> None:
    array = ARRAYS[kind]()
    if codec == "png" and array.dtype == np.float32:
        with pytest.raises(ValueError, match="png cannot hold float32"):
            encode_image(array, codec=codec)
        return
    blob = encode_image(array, codec=codec)
    assert blob_codec(blob) == codec
    out = decode_image(blob)
    assert out.dtype == array.dtype and out.shape == array.shape
    # Bitwise equality: NaN, inf and -0.0 included.
    assert out.tobytes() == array.tobytes()


@pytest.mark.parametrize("codec", ("zstd1", "lz4"))
def test_non_contiguous_input(codec: str) -> None:
    array = _depth()[::2, 1::3]
    assert not array.flags.c_contiguous
    assert np.array_equal(decode_image(encode_image(array, codec=codec)), array)


def test_compressible_images_shrink() -> None:
    instances = _instances()
    for codec in ("zstd1", "lz4"):
        assert len(encode_image(instances, codec=codec)) < instances.nbytes / 20


@pytest.mark.parametrize("codec", CODECS)
def test_cut_payload_is_a_codec_error(codec: str) -> None:
    blob = encode_image(_depth(), codec=codec)
    with pytest.raises(ImageCodecError, match=codec):
        decode_image(blob[: len(blob) // 2])


@pytest.mark.parametrize("codec", CODECS)
def test_garbage_payload_is_a_codec_error(codec: str) -> None:
    blob = encode_image(_depth(), codec=codec)
    garbage = blob[:10] + RNG.integers(0, 256, len(blob) - 10, dtype=np.uint8).tobytes()
    with pytest.raises(ImageCodecError, match=codec):
        decode_image(garbage)


@pytest.mark.parametrize("codec", CODECS)
def test_header_that_does_not_fit_the_payload(codec: str) -> None:
    blob = bytearray(encode_image(_instances(), codec=codec))
    blob[6:8] = (H + 1).to_bytes(2, "little")  # height field of the header
    with pytest.raises(ImageCodecError, match=f"{W}x{H + 1}"):
        decode_image(bytes(blob))


def test_short_and_unknown_blobs() -> None:
    with pytest.raises(ImageCodecError, match="shorter than its 10-byte header"):
        decode_image(b"lz4\0")
    blob = b"jpeg" + encode_image(_instances(), codec="lz4")[4:]
    with pytest.raises(ImageCodecError, match="unknown codec magic b'jpeg'"):
        decode_image(blob)
    damaged = bytearray(encode_image(_instances(), codec="lz4"))
    damaged[4] = 9
    with pytest.raises(ImageCodecError, match="unknown dtype code 9"):
        decode_image(bytes(damaged))


def test_zstd1_blobs_of_earlier_lakes_still_decode() -> None:
    # A zstd1 blob as written before lz4 existed: header, then a zstd level-1 frame of the raw array.
    import struct

    import zstandard

    array = _depth()
    header = struct.pack("<4sBBHH", b"zstd", 2, 1, H, W)
    blob = header + zstandard.ZstdCompressor(level=1).compress(array.tobytes())
    assert np.array_equal(decode_image(blob), array)


def test_encode_rejects_what_it_cannot_hold() -> None:
    with pytest.raises(ValueError, match="unknown image codec 'jpeg'"):
        encode_image(_instances(), codec="jpeg")
    with pytest.raises(ValueError, match="dtype must be uint8, uint16 or float32"):
        encode_image(np.zeros((2, 2), np.int64))
    with pytest.raises(ValueError, match="HxW or HxWxC"):
        encode_image(np.zeros(4, np.uint8))


def test_scene_codec_settings() -> None:
    assert scene_codecs(AUTO) == AUTO_CODECS
    assert scene_codecs("lz4") == {"rgb": "lz4", "depth": "lz4", "instances": "lz4"}
    assert scene_codecs("depth=zstd1") == {**AUTO_CODECS, "depth": "zstd1"}
    with pytest.raises(ValueError, match="names column 'color'"):
        scene_codecs("color=lz4")
    with pytest.raises(ValueError, match="unknown image codec 'lz5'"):
        scene_codecs("depth=lz5")
    assert codecs_label(scene_codecs("png")) == "png"
    mixed = codecs_label(scene_codecs("rgb=zstd1,depth=lz4,instances=zstd1"))
    assert mixed == "rgb=zstd1,depth=lz4,instances=zstd1"
    assert scene_codecs(mixed) == {"rgb": "zstd1", "depth": "lz4", "instances": "zstd1"}
