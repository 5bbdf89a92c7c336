"""``vibkit ingest SRC... -o OUT.mcap``: vendor files into one MCAP store."""

from __future__ import annotations

import argparse
import contextlib
import json
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

from ..config import ModelConfig, load_config
from ..errors import ParameterError
from ..io import detect_format, file_sha256, load, loader, safe_names
from ..io.atomic import check_output
from ..io.store import McapRecordingWriter, RecordingStream
from ..recording import Channel, Recording
from ._common import add_force, progress, reader_options

FORMAT_CHOICES = ("auto", "sie", "uff", "rpc3", "edaq-csv", "csv", "wav", "tdms", "mdf", "mcap")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ingest", help="vendor files -> one MCAP store",
                       description="Read one or more vendor files (eDAQ SIE, UFF58, RPC III, eDAQ ASCII, CSV, "
                                   "WAV, TDMS, MDF4) and write their channels into one MCAP store.")
    p.add_argument("sources", nargs="+", metavar="SRC", help="vendor file(s); their channels must have distinct names")
    p.add_argument("-o", "--output", required=True, metavar="OUT.mcap", help="MCAP file to write")
    p.add_argument("--format", default="auto", metavar="|".join(FORMAT_CHOICES),
                   help="format of the sources (default: detect each by content)")
    add_force(p)
    p.add_argument("--attach", action="store_true", help="store each source file as an MCAP attachment")
    p.add_argument("--fs", type=float, metavar="HZ", help="sample rate for sources that do not state one (csv, ...)")
    p.add_argument("--config", metavar="M.toml",
                   help="model config whose [channels] table names the tacho, speed, torque and stress channels: "
                        "they are stored with those roles (vendor files give roles only by unit; a tacho in V "
                        "would be 'other')")
    p.add_argument("--block-s", type=float, default=1.0, metavar="S", help="samples per message, in s (default 1)")
    p.add_argument("--compression", default="auto", choices=("auto", "none", "lz4", "zstd"),
                   help="chunk compression (default auto, per channel by a trial on its first chunk: zstd if it "
                        "saves >= 15 %%, else lz4 if >= 10 %%, else none)")
    p.set_defaults(func=run)


@contextlib.contextmanager
def open_source(path: Path, fmt: str, fs: float | None) -> Iterator[RecordingStream]:
    """A source as a stream of blocks: streamed when its loader has ``open_stream``, else read whole."""
    fmt = detect_format(path) if fmt == "auto" else fmt
    mod = loader(fmt)
    options = reader_options(path, fmt, mod, fs)
    if hasattr(mod, "open_stream"):
        with mod.open_stream(path, **options) as s:
            meta = dict(s.metadata)
            if fmt != "mcap":  # as io.load() records a vendor file
                meta.update(source_file=path.name, source_sha256=file_sha256(path), source_format=fmt)
            named = safe_names(Recording(s.channels), path)  # as io.load() names channels
            rename = dict(zip((c.name for c in s.channels), named.names, strict=True))
            yield RecordingStream(meta, named.channels, ((rename[n], b) for n, b in s.blocks), s.n_blocks)
        return
    rec = load(path, format=fmt, **options)
    templates = tuple(ch.replace(data=ch.data[:0]) for ch in rec.channels)
    pieces = [(ch, k) for ch in rec.channels for k in range(0, ch.n_samples, _piece(ch))]
    yield RecordingStream(rec.metadata, templates, ((ch.name, ch.data[k:k + _piece(ch)]) for ch, k in pieces),
                          len(pieces))


def with_config_role(ch: Channel, config: ModelConfig) -> Channel:
    """`ch` with the role the config's [channels] table gives it (ChannelMap.roles), else unchanged.

    A tacho also gets the config's ``tacho_pulses_per_rev`` (when the config gives it) as its
    ``pulses_per_rev`` metadata, which is what a verb without --config reads.
    """
    roles = config.channels.roles()
    if ch.name not in roles:
        return ch
    key, role = roles[ch.name]
    if role == "stress" and ch.role == "strain":
        return ch  # a strain gauge named as the stress channel stays a strain channel
    if ch.role not in (role, "other"):
        raise ParameterError(f"{config.source}: [channels] {key} names channel {ch.name!r} ({ch.unit}), which the "
                             f"source gives the role {ch.role!r}, not {role!r}")
    if role == "tacho" and "channels.tacho_pulses_per_rev" in config.given_keys:
        return ch.replace(role=role, metadata={**ch.metadata, "pulses_per_rev": int(config.channels.tacho_pulses_per_rev)})
    return ch.replace(role=role)


def _piece(ch: Channel) -> int:
    """Samples per progress step of a channel read whole (about 1 MiB)."""
    return max(1, (1 << 20) // ch.data.dtype.itemsize)


def merge_metadata(items: Sequence[tuple[Path, Mapping[str, object]]]) -> dict[str, object]:
    """Recording metadata of several sources: equal values kept, differing ones joined with '; '."""
    if len(items) == 1:
        return dict(items[0][1])
    keys: list[str] = []
    for _, m in items:
        keys.extend(k for k in m if k not in keys)
    out: dict[str, object] = {}
    for k in keys:
        vals = [m[k] for _, m in items if k in m]
        same = all(json.dumps(v, sort_keys=True, default=str) == json.dumps(vals[0], sort_keys=True, default=str)
                   for v in vals)
        out[k] = vals[0] if same else "; ".join(str(v) for v in vals)
    out["sources"] = [{"file": p.name, "sha256": m.get("source_sha256", ""), "format": m.get("source_format", "")}
                      for p, m in items]
    return out


def run(args: argparse.Namespace) -> int:
    out = Path(args.output)
    sources = [Path(s) for s in args.sources]
    if args.format not in FORMAT_CHOICES:
        loader(args.format)  # raises with the nearest known format
    for i, s in enumerate(sources):
        if s in sources[:i]:
            raise ParameterError(f"{s}: source given twice")
    config = load_config(args.config) if args.config else None
    cfg_roles = config.channels.roles() if config is not None else {}
    check_output(out, overwrite=args.force, sources=(*sources, *([Path(args.config)] if args.config else [])))
    owner: dict[str, Path] = {}
    metas: list[tuple[Path, Mapping[str, object]]] = []
    writer: McapRecordingWriter | None = None
    n_bytes = 0
    try:
        for src in sources:
            with open_source(src, args.format, args.fs) as stream:
                for ch in stream.channels:
                    if ch.name in owner:
                        raise ParameterError(f"channel {ch.name!r} is in both {owner[ch.name]} and {src}; "
                                             "rename one (channel names must be unique in a recording)")
                    owner[ch.name] = src
                if writer is None:
                    writer = McapRecordingWriter(out, metadata=stream.metadata, overwrite=args.force,
                                                 block_s=args.block_s, compression=args.compression,
                                                 sources=tuple(sources))
                metas.append((src, stream.metadata))
                for ch in stream.channels:
                    writer.add_channel_like(with_config_role(ch, config) if config is not None else ch)
                for name, samples in progress(stream.blocks, total=stream.n_blocks, desc=src.name, unit="block"):
                    writer.write_block(name, samples)
                    n_bytes += samples.nbytes
                for ch in stream.channels:
                    writer.close_channel(ch.name)
            if args.attach:
                writer.attach(src)
        if writer is None:  # pragma: no cover - argparse requires one SRC
            raise ParameterError("no source file given")
        missing = [(key, name) for name, (key, _role) in cfg_roles.items() if name not in owner]
        if missing:
            key, name = missing[0]
            raise ParameterError(f"{config.source}: [channels] {key} names channel {name!r}, which the source(s) lack; "
                                 f"they hold {', '.join(sorted(owner))}")
        # log times count from the first source's start_time (kept); other keys are merged
        merged = merge_metadata(metas)
        writer.update_metadata(**{k: v for k, v in merged.items() if k != "start_time"})
        writer.finish()
    except BaseException as exc:
        if writer is not None:
            writer.abort(type(exc), exc, exc.__traceback__)
        raise
    size = out.stat().st_size
    extra = " (sources attached)" if args.attach else ""
    print(f"{out}: {len(owner)} channels from {len(sources)} file(s), {n_bytes / 1e6:.1f} MB of samples "
          f"-> {size / 1e6:.1f} MB MCAP{extra}")
    return 0
