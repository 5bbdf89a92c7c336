"""``vibkit batch``: many recordings through the analysis layer on dask.distributed.

:func:`run` is the Python form of the verb. Each recording is one dask task (``pure=False``) that a
worker runs alone: it hashes the file, reads it, runs the named analyses of :mod:`vibkit.analysis`
one after the other, writes ``OUT_DIR/<stem>/<analysis>.json`` (the JSON the single-file verb's
``--json`` writes, byte for byte) and last ``OUT_DIR/<stem>/_done.json`` (sha256, config and
analyses of the results, and the summary row). Every file is written atomically
(:mod:`vibkit.io.atomic`), so an interrupted batch leaves finished recordings complete and the
others absent; a rerun skips each recording whose ``_done.json`` holds the same sha256, config and
analyses, and retries those that failed.

A recording that fails (a corrupt file, an analysis that cannot run on it) becomes a row with
``status = "error"`` and the one-line message; the others go on. The summary
(``OUT_DIR/summary.parquet`` and ``summary.csv``) has one row per recording: ``file``, ``sha256``,
``status``, ``error``, ``seconds``, ``skipped`` and the headline columns of each analysis
(:func:`vibkit.analysis.headline`).

``OUT_DIR/batch.json`` records the config of the batch; an OUT_DIR that holds another batch's
results for a different config is refused unless ``force`` (other analyses in the same OUT_DIR are
fine: a recording is analysed again when its ``_done.json`` names other analyses).

Memory: a worker holds one recording at a time (one thread per worker). Of an MCAP recording it
reads only the channels its analyses use (decided on the channels' metadata: the speed source, the
response channels, the stress gauge; ``info`` reads none; ``diagnose`` all), and ``intensity``
reads its channels one at a time; the summary column ``channels_read`` says how many channels were
read. Another format is read whole (docs/batch.md states the bound).
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import json
import logging
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .analysis import ANALYSES
from .config import ModelConfig
from .errors import ParameterError, VibkitError, nearest

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = ["DEFAULT_ANALYSES", "RECORDING_SUFFIXES", "check_options", "check_out_dir", "expand_paths", "parse_analyses",
           "process_recording", "run"]

log = logging.getLogger(__name__)

#: what ``vibkit batch`` runs without ``--analyses``: the analyses that need no drivetrain config
DEFAULT_ANALYSES = ("info", "intensity")
#: file names a folder is searched for (a glob or a named file may be anything vibkit reads)
RECORDING_SUFFIXES = (".mcap", ".uff", ".unv", ".sie", ".rsp", ".rpc", ".csv", ".txt", ".wav", ".tdms", ".mf4",
                      ".mdf", ".txt.gz", ".csv.gz", ".uff.gz")
_SUMMARY_COLUMNS = ("file", "sha256", "status", "error", "seconds", "skipped", "channels_read")
_DONE = "_done.json"
_SPEED_USERS = ("orders", "extract", "intensity", "polygon", "sidebands", "fatigue", "modes")  # take the speed reference when there is one


def parse_analyses(text: str | Sequence[str] | None) -> tuple[str, ...]:
    """``"info,intensity"`` (or a sequence) as a tuple of known analysis names, in the order given."""
    if text is None:
        return DEFAULT_ANALYSES
    items = [a.strip() for a in (text.split(",") if isinstance(text, str) else text)]
    items = [a for a in items if a]
    if not items:
        raise ParameterError("--analyses is empty; known: " + ",".join(ANALYSES))
    for a in items:
        if a not in ANALYSES:
            raise ParameterError(f"--analyses: {a!r} is not an analysis{nearest(a, ANALYSES)}; known: {','.join(ANALYSES)}")
    return tuple(dict.fromkeys(items))


def _is_recording_name(p: Path) -> bool:
    name = p.name.lower()
    return not name.startswith(".") and any(name.endswith(s) for s in RECORDING_SUFFIXES)


def expand_paths(paths: Iterable[str | Path]) -> list[Path]:
    """Files, folders (searched recursively for recording files) and globs, as a sorted list of files.

    In a folder, a vendor file beside an MCAP of the same name (``RUN.uff`` next to ``RUN.mcap``) is
    the same recording: only the MCAP is taken.

    Raises
    ------
    ParameterError
        A path that does not exist, a glob that matches nothing, a folder with no recording.
    """
    out: dict[Path, None] = {}
    for raw in paths:
        s = str(raw)
        p = Path(s)
        if p.is_file():
            out[p] = None
        elif p.is_dir():
            found = sorted(q for q in p.rglob("*") if q.is_file() and _is_recording_name(q))
            mcap_stems = {(q.parent, q.name.split(".")[0]) for q in found if q.suffix.lower() == ".mcap"}
            found = [q for q in found if q.suffix.lower() == ".mcap" or (q.parent, q.name.split(".")[0]) not in mcap_stems]
            if not found:
                raise ParameterError(f"{p}: folder holds no recording (files ending {', '.join(RECORDING_SUFFIXES)})")
            out.update(dict.fromkeys(found))
        elif glob.has_magic(s):
            hits = sorted(Path(h) for h in glob.glob(s, recursive=True) if Path(h).is_file())
            if not hits:
                raise ParameterError(f"{s}: the pattern matches no file")
            out.update(dict.fromkeys(hits))
        else:
            raise ParameterError(f"{p}: no such file or folder")
    return list(out)


def _stems(files: Sequence[Path]) -> list[str]:
    """Result folder names: the file's stem, made unique by a short hash of its path when two share one."""
    base = [f.name.split(".")[0] or "_" for f in files]
    counts: dict[str, int] = {}
    for b in base:
        counts[b] = counts.get(b, 0) + 1
    out = []
    for f, b in zip(files, base, strict=True):
        if counts[b] > 1:
            b = f"{b}-{hashlib.sha256(str(f.resolve()).encode()).hexdigest()[:8]}"
        out.append(b)
    return out


@dataclass(frozen=True, slots=True)
class _ConfigSpec:
    """What the workers load: a config file, a config object, or None (NAME.toml beside each recording,
    else the seed gearbox)."""

    path: str | None = None
    config: ModelConfig | None = None

    @property
    def fingerprint(self) -> str:
        from .config import dumps_config

        if self.config is not None:
            return "sha256:" + hashlib.sha256(dumps_config(self.config).encode()).hexdigest()
        if self.path is not None:
            return "sha256:" + hashlib.sha256(Path(self.path).read_bytes()).hexdigest()
        return "beside-or-seed"

    def for_recording(self, path: Path) -> tuple[ModelConfig, str]:
        from .config import load_config

        if self.config is not None:
            return self.config, self.config.source or "given"
        if self.path is not None:
            return load_config(self.path), self.path
        beside = _config_beside(path)
        return (load_config(beside), str(beside)) if beside else (load_config(None), "seed gearbox")


def _config_beside(p: Path) -> Path | None:
    from .cli._common import config_beside  # the one rule of every verb

    return config_beside(p)


def _config_spec(config: ModelConfig | str | Path | None) -> _ConfigSpec:
    if config is None:
        return _ConfigSpec()
    if isinstance(config, ModelConfig):
        return _ConfigSpec(config=config)
    from .config import load_config

    load_config(config)  # a bad config is refused before any worker starts
    return _ConfigSpec(path=str(config))


# -- one recording (runs on a worker) --------------------------------------------------------------
def _json_text(obj: Any) -> bytes:
    """The bytes ``emit_json(obj, FILE)`` writes (vibkit.cli._common): indent 2, NaN as null."""
    from .analysis import jsonable

    return (json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n").encode()


def check_options(analyses: Sequence[str], options: Mapping[str, Any] | None) -> dict[str, Any]:
    """`options` (analysis name -> its options dataclass of :mod:`vibkit.analysis`) checked against
    `analyses`; ``extract`` needs one (the orders to extract have no default)."""
    from . import analysis as A

    kinds = {"spectrum": A.SpectrumOptions, "orders": A.OrdersOptions, "extract": A.ExtractOptions,
             "intensity": A.IntensityOptions, "polygon": A.PolygonOptions, "sidebands": A.SidebandOptions,
             "fatigue": A.FatigueOptions, "modes": A.ModesOptions, "diagnose": A.DiagnoseOptions}
    opts = dict(options or {})
    for name, o in opts.items():
        if name not in kinds:
            raise ParameterError(f"options: {name!r} is not an analysis with options{nearest(name, tuple(kinds))}; "
                                 f"known: {','.join(kinds)}")
        if not isinstance(o, kinds[name]):
            raise ParameterError(f"options[{name!r}] must be a vibkit.analysis.{kinds[name].__name__}, "
                                 f"got {type(o).__name__}")
        o_check = getattr(o, "check", None)
        if o_check is not None:
            o_check()
    if "extract" in analyses and "extract" not in opts:
        raise ParameterError("--analyses extract needs the orders to extract: --extract-orders ORDER[,ORDER...] "
                             "(Python: options={'extract': ExtractOptions(orders=(20.0,))})")
    return {k: v for k, v in opts.items() if k in analyses}


def _options_key(options: Mapping[str, Any]) -> dict[str, Any]:
    """`options` as JSON (the resume key: results of other options are not reused)."""
    import dataclasses

    from .analysis import jsonable

    return {k: jsonable(dataclasses.asdict(v)) for k, v in sorted(options.items())}


def _analysis_json(name: str, path: Path, rec: Any, cfg: ModelConfig, speed: Any,
                   load: Any = None, options: Mapping[str, Any] | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """The verb's JSON object and the summary columns of one analysis (`load`: intensity's channel reader;
    `options`: the analyses' options dataclasses, defaults for those it does not name)."""
    from . import analysis as A

    kw = {"options": options[name]} if options and name in options else {}
    if name == "info":
        from .cli.info import describe

        d = describe(path)
        return d, A.headline("info", d)
    if name == "spectrum":
        res = A.spectrum(rec, cfg, **kw)
    elif name == "orders":
        res = A.orders(rec, cfg, **kw, speed=speed)
    elif name == "extract":
        res = A.extract(rec, cfg, **kw, speed=speed)
    elif name == "intensity":
        res = A.intensity(rec, cfg, **kw, speed=speed, load=load)
    elif name == "polygon":
        res = A.polygon(rec, cfg, **kw, speed=speed)
    elif name == "sidebands":
        res = A.sidebands(rec, cfg, **kw, speed=speed)
    elif name == "fatigue":
        res = A.fatigue(rec, cfg, **kw, speed=speed)
    elif name == "modes":
        res = A.modes(rec, cfg, **kw, speed=speed)
    else:
        res = A.diagnose(rec, cfg, **kw)
    return res.to_json(), A.headline(name, res)


def _skeleton(path: Path) -> Any:
    """For an MCAP file, a Recording that describes its channels without their samples (names, roles,
    units, rates, lengths, directions, metadata: what the analyses choose channels by); None for
    another format."""
    import numpy as np

    from .io import detect_format
    from .io.store import McapStore
    from .recording import Channel, Recording

    if detect_format(path) != "mcap":
        return None
    with McapStore(path) as st:
        # zero-stride arrays: the right length (durations, windows) and no memory
        chans = tuple(Channel(i.name, np.broadcast_to(np.zeros(1, np.dtype(i.dtype)), (i.n_samples,)), i.fs, i.unit,
                              i.role, i.start_time, i.scale, i.offset, i.first_sample, i.location,  # type: ignore[arg-type]
                              i.direction, i.calibration, i.metadata)
                      for i in st.channels)
        return Recording(chans, dict(st.metadata))


def _channel_reader(path: Path, read: set[str]) -> Any:
    """``load(name) -> Channel`` reading one channel of the MCAP `path` (its name added to `read`)."""
    def load(name: str) -> Any:
        from .io.store import McapStore

        read.add(name)
        with McapStore(path) as st:
            return st.read_channel(name)

    return load


def _channels_needed(skel: Any, cfg: ModelConfig, analyses: Sequence[str],
                     options: Mapping[str, Any] | None = None) -> tuple[list[str] | None, dict[str, str]]:
    """The channels `analyses` read, decided on the skeleton (None: every channel), and the analyses
    that cannot run (their one-line error, as the verb gives it: the choice sees every channel)."""
    from . import analysis as A
    from .dsp.speed import speed_choice

    need: dict[str, None] = {}
    errors: dict[str, str] = {}
    opts = dict(options or {})
    if any(a in _SPEED_USERS for a in analyses) and A.has_speed_channel(skel, cfg):
        try:
            need[speed_choice(skel, cfg).channel] = None
            # every channel the config names that the recording holds: the speed choice checks them
            cm = cfg.channels
            need.update(dict.fromkeys(n for n in (cm.tacho, cm.speed, cm.torque) if n and n in skel))
        except VibkitError as exc:
            errors["speed"] = str(exc)
    for a in analyses:
        try:
            if a == "diagnose":
                return None, errors  # the model is compared with every response channel
            if a == "intensity":
                continue  # reads its channels one at a time itself (vibration_intensity's load)
            if a == "polygon":
                need.update(dict.fromkeys(c.name for c in A.response_channels(skel, cfg)))
            elif a in ("sidebands", "spectrum", "orders", "extract"):
                o = opts.get(a)
                name = getattr(o, "channel", None)
                need[A.response_channels(skel, cfg, [name] if name else None)[0].name] = None
            elif a == "modes":
                o = opts.get(a)
                chans = A.modes_channels(skel, cfg, getattr(o, "channels", None))
                if any(n not in skel for n in chans):
                    return None, errors  # read whole: the analysis names the absent channel as the verb does
                need.update(dict.fromkeys(chans))
            elif a == "fatigue":
                need[A.stress_channel(skel, cfg).name] = None
        except VibkitError as exc:
            errors[a] = str(exc)
    return list(need), errors


def process_recording(path: str | Path, out_dir: str | Path | None, stem: str, analyses: Sequence[str],
                      config: _ConfigSpec, config_fingerprint: str,
                      options: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Run `analyses` on one recording and write its results; the summary row (never raises for bad input).

    One thread per recording (:func:`vibkit.dsp.threads.limit_threads`): the batch runs recordings side by side,
    one per worker thread, so an analysis that would use every core would oversubscribe them.
    """
    from .dsp.threads import limit_threads

    with limit_threads(1):
        return _process_recording(path, out_dir, stem, analyses, config, config_fingerprint, options)


def _process_recording(path: str | Path, out_dir: str | Path | None, stem: str, analyses: Sequence[str],
                       config: _ConfigSpec, config_fingerprint: str,
                       options: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Run `analyses` on one recording and write its results; the summary row (never raises for bad input).

    A recording whose ``_done.json`` holds the same sha256, config and analyses is not analysed again:
    its row is read back with ``skipped = True``.
    """
    import warnings

    from .io import file_sha256, load
    from .io.atomic import atomic_write_bytes

    t0 = time.perf_counter()
    path = Path(path)
    row: dict[str, Any] = {"file": str(path), "sha256": "", "status": "ok", "error": "", "seconds": 0.0, "skipped": False,
                           "channels_read": 0}
    folder = Path(out_dir) / stem if out_dir is not None else None
    try:
        row["sha256"] = file_sha256(path)
    except OSError as exc:
        row.update(status="error", error=f"{path}: cannot read: {exc.strerror or exc}")
        return row
    key: dict[str, Any] = {"sha256": row["sha256"], "config": config_fingerprint, "analyses": list(analyses)}
    if options:
        key["options"] = _options_key(options)
    if folder is not None and (folder / _DONE).is_file():
        with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
            done = json.loads((folder / _DONE).read_text())
            same = all(done.get(k) == v for k, v in key.items()) and done.get("options") == key.get("options")
            if same and done["row"]["status"] == "ok":
                return {**done["row"], "file": str(path), "skipped": True}
    errors: list[str] = []
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a warning of one recording is not the batch's output
            cfg, _cfg_name = config.for_recording(path)
            # an MCAP recording is read with only the channels its analyses use (info reads none)
            skel = _skeleton(path)
            needed, early = _channels_needed(skel, cfg, analyses, options) if skel is not None else (None, {})
            if needed is None:
                rec = load(path)
            elif needed:
                rec = load(path, channels=needed)
            else:
                rec = skel
            speed = None
            from .analysis import has_speed_channel
            from .dsp.speed import speed_reference

            speed_error = early.get("speed")
            if speed_error is None and any(a in _SPEED_USERS for a in analyses) and has_speed_channel(rec, cfg):
                try:  # computed once for the analyses that take it (each would compute the same)
                    speed = speed_reference(rec, cfg)
                except VibkitError as exc:
                    speed_error = str(exc)
            read: set[str] = set(rec.names) if needed != [] else set()
            for name in analyses:
                if name in early:
                    errors.append(f"{name}: {early[name]}")
                    continue
                if speed_error is not None and name in _SPEED_USERS:  # the verb stops at the same error
                    errors.append(f"{name}: {speed_error}")
                    continue
                load = None
                if name == "intensity" and skel is not None:  # one channel at a time, on the full description
                    load = _channel_reader(path, read)
                try:
                    obj, head = _analysis_json(name, path, skel if load is not None else rec, cfg, speed, load, options)
                except VibkitError as exc:
                    errors.append(f"{name}: {exc}")
                    continue
                row.update(head)
                if folder is not None:
                    atomic_write_bytes(folder / f"{name}.json", _json_text(obj), overwrite=True)
            row["channels_read"] = len(read)
    except VibkitError as exc:
        errors.append(str(exc))
    except MemoryError:
        errors.append(f"{path}: out of memory")
    except Exception as exc:  # a batch boundary: one recording's internal error is its row, not the batch's end
        log.exception("batch: %s", path)
        errors.append(f"internal error: {type(exc).__name__}: {exc}")
    if errors:
        row.update(status="error", error="; ".join(" ".join(e.split()) for e in errors))
    row["seconds"] = round(time.perf_counter() - t0, 3)
    if folder is not None:
        atomic_write_bytes(folder / _DONE, _json_text({**key, "row": row}), overwrite=True)
    return row


# -- the batch -------------------------------------------------------------------------------------
def check_out_dir(out_dir: str | Path, config: ModelConfig | str | Path | None, *, force: bool) -> str:
    """Refuse an `out_dir` that holds another batch's results (a different config) unless `force`, or that
    is a non-empty folder of something else; record this batch's config in ``batch.json``. Returns the
    config's fingerprint."""
    from .io.atomic import atomic_write_bytes

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ParameterError(f"{out_dir}: OUT_DIR exists and is not a folder")
    fingerprint = _config_spec(config).fingerprint
    mpath = out_dir / "batch.json"
    if mpath.is_file() and not force:
        try:
            old = json.loads(mpath.read_text())
        except (OSError, ValueError):
            old = {}
        if old.get("config") != fingerprint:
            raise ParameterError(f"{out_dir}: holds another batch's results for a different config ({old.get('config')!r}, "
                                 f"now {fingerprint!r}); use --force or another OUT_DIR")
    elif not mpath.is_file() and out_dir.is_dir() and any(out_dir.iterdir()) and not force:
        raise ParameterError(f"{out_dir}: exists and is not a vibkit batch folder (no batch.json); use --force or another OUT_DIR")
    atomic_write_bytes(mpath, _json_text({"vibkit_batch": 1, "config": fingerprint}), overwrite=True)
    return fingerprint


def _frame(rows: list[dict[str, Any]], analyses: Sequence[str]) -> pd.DataFrame:
    import pandas as pd

    df = pd.DataFrame(rows)
    for c in _SUMMARY_COLUMNS:
        if c not in df.columns:
            df[c] = pd.Series(dtype=object)
    rest = [c for c in df.columns if c not in _SUMMARY_COLUMNS]
    df = df[[*_SUMMARY_COLUMNS, *rest]]
    return df.sort_values("file", kind="stable").reset_index(drop=True)


def write_summary(df: pd.DataFrame, out_dir: Path) -> tuple[Path, Path]:
    """``summary.parquet`` (pyarrow) and ``summary.csv`` in `out_dir`, each written atomically."""
    import io as _io

    from .io.atomic import atomic_write_bytes

    buf = _io.BytesIO()
    df.to_parquet(buf, engine="pyarrow", index=False)
    pq = atomic_write_bytes(out_dir / "summary.parquet", buf.getvalue(), overwrite=True)
    csv = atomic_write_bytes(out_dir / "summary.csv", df.to_csv(index=False).encode(), overwrite=True)
    return pq, csv


Progress = Callable[[dict[str, Any], int, int], None]


def run(paths: Iterable[str | Path], config: ModelConfig | str | Path | None = None,
        analyses: str | Sequence[str] | None = None, client: Any = None, *, out_dir: str | Path | None = None,
        force: bool = False, workers: int | None = None, progress: Progress | None = None,
        options: Mapping[str, Any] | None = None) -> pd.DataFrame:
    """Run `analyses` on every recording of `paths` on a dask cluster; one summary row per recording.

    Parameters
    ----------
    paths : iterable of str or Path
        Files, folders (searched recursively) and globs (:func:`expand_paths`).
    config : ModelConfig, path or None
        The config of every recording; None: ``NAME.toml`` beside each recording, else the seed gearbox.
    analyses : str or sequence of str, optional
        Names of :data:`vibkit.analysis.ANALYSES` (``"info,intensity"``); default :data:`DEFAULT_ANALYSES`.
    client : dask.distributed.Client, optional
        The cluster to run on; None starts a LocalCluster of `workers` processes (one thread each)
        and closes it afterwards.
    out_dir : path, optional
        Where the per-recording JSON, ``_done.json`` markers and the summary go; None keeps the
        results in the returned frame only (nothing is skipped).
    force : bool
        Use an `out_dir` that holds another batch's results.
    workers : int, optional
        Workers of the LocalCluster (default: the machine's cores, at most the number of recordings).
    progress : callable, optional
        Called as ``progress(row, n_done, n_total)`` after each recording.
    options : mapping, optional
        Analysis name -> its options dataclass of :mod:`vibkit.analysis` (``{"extract":
        ExtractOptions(orders=(20.0, 85.0))}``); an analysis not named runs with its verb's defaults.
        ``extract`` needs one: the orders to extract have no default.

    Returns
    -------
    pandas.DataFrame
        One row per recording (:data:`_SUMMARY_COLUMNS` first, then the headline columns).

    Raises
    ------
    ParameterError
        No recording in `paths`, an unknown analysis, a bad config, an `out_dir` of another batch,
        ``extract`` without its options.
    """
    files = expand_paths(paths)
    names = parse_analyses(analyses)
    opts = check_options(names, options)
    spec = _config_spec(config)
    fingerprint = spec.fingerprint
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        check_out_dir(out, config, force=force)
    own = client is None
    cluster = None
    if own:
        import os

        from dask.distributed import Client, LocalCluster

        n = max(1, min(workers or (os.cpu_count() or 1), len(files)))
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR)
        client = Client(cluster)
    rows: list[dict[str, Any]] = []
    try:
        from dask.distributed import as_completed

        futs = [client.submit(process_recording, str(f), None if out is None else str(out), stem, names, spec, fingerprint,
                              opts, pure=False, key=f"vibkit-batch-{stem}-{time.monotonic_ns()}")
                for f, stem in zip(files, _stems(files), strict=True)]
        for fut in as_completed(futs):
            try:
                row = fut.result()
            except Exception as exc:  # a worker lost (killed, out of memory): that recording's row
                idx = futs.index(fut)
                row = {"file": str(files[idx]), "sha256": "", "status": "error", "skipped": False, "seconds": 0.0,
                       "error": f"worker failed: {type(exc).__name__}: {' '.join(str(exc).split())}"}
            rows.append(row)
            if progress is not None:
                progress(row, len(rows), len(files))
    finally:
        if rows and out is not None:
            write_summary(_frame(rows, names), out)
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
    return _frame(rows, names)
