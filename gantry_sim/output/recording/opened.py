"""What a recording opens on: the blueprint a ``.rrd`` file carries, read back from the file
(:func:`opened_blueprint`), as ``rerun FILE.rrd`` alone shows it, and a variant of it that
opens another tab (:func:`save_variant`, for the screenshots of the other tabs).

A blueprint is a store of its own in the file (one per ``send_blueprint``; the viewer makes
the last one sent active): one entity per container (``/container/UUID``) and view
(``/view/UUID``, its properties below it: ``TimeAxis``, ``VisibleTimeRanges``,
``ViewContents``), the viewport (``/viewport``, naming the root container) and the panels
(``/time_panel``)."""

from __future__ import annotations

import uuid
from pathlib import Path
from typing import NamedTuple

import pyarrow as pa
import rerun as rr
import rerun.blueprint.archetypes as rrba
import rerun.chunk as rc


class OpenedView(NamedTuple):
    """A view of the blueprint a recording opens with.

    Attributes
    ----------
    tab : the name of the tab it is in.
    kind : rerun's class of the view (``TimeSeries``, ``TextDocument``, ``TextLog``, ...).
    name : its title.
    contents : its entity queries (``/axes/x/error``, ``- /path`` to leave one out).
    view_range : its time axis's range (s), or None: rerun's own (the data's range).
    time_ranges : its visible time ranges: (timeline, start s or None, end s or None; None
        an unbounded end).
    """

    tab: str
    kind: str
    name: str
    contents: tuple[str, ...]
    view_range: tuple[float | None, float | None] | None
    time_ranges: tuple[tuple[str, float | None, float | None], ...]


class Opened(NamedTuple):
    """The blueprint a recording opens with: its active tab's name, the time panel's
    timeline, its views, the tabs' container entity and each tab's (name -> entity path)."""

    active_tab: str
    timeline: str
    views: tuple[OpenedView, ...]
    tabs_container: str
    tabs: dict[str, str]


def _seconds(ns) -> float | None:
    return None if ns is None else ns / 1e9


def _sent_at(reader, store) -> int:
    """When the blueprint ``store`` was sent: its chunks' latest ``log_time`` (ns)."""
    latest = 0
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        if "log_time" in batch.schema.names:
            times = batch.column("log_time").cast(pa.int64()).to_pylist()
            latest = max([latest, *(t for t in times if t is not None)])
    return latest


def _store(path: Path):
    """The file's reader and the blueprint the viewer makes active: each send_blueprint is a
    store of its own, and the viewer takes the last one sent (``blueprints()`` lists them in
    no such order)."""
    reader = rc.RrdReader(str(path))
    stores = reader.blueprints()
    if not stores:
        raise ValueError(f"{path} carries no blueprint")
    return reader, max(stores, key=lambda store: _sent_at(reader, store))


def _entities(path: Path) -> dict[str, dict]:
    """The blueprint's entities: path -> component column name -> its last value."""
    reader, store = _store(path)
    out: dict[str, dict] = {}
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:  # a component (rerun.controls.RowId and the timelines aside)
                out.setdefault(chunk.entity_path, {})[name] = batch.column(name).to_pylist()[-1]
    return out


def opened_blueprint(path: str | Path) -> Opened:
    """The blueprint the recording at ``path`` opens with (its last). Raises ValueError when
    the file carries none."""
    ents = _entities(Path(path))

    def first(entity: str, component: str, default=None):
        values = ents.get(entity, {}).get(component)
        return values[0] if values else default

    def views_of(entity: str, tab: str):
        if entity.startswith("/view/"):
            axis = first(f"{entity}/TimeAxis", "TimeAxis:view_range")
            ranges = ents.get(f"{entity}/VisibleTimeRanges", {}).get("VisibleTimeRanges:ranges")
            yield OpenedView(
                tab,
                first(entity, "ViewBlueprint:class_identifier", ""),
                first(entity, "ViewBlueprint:display_name", ""),
                tuple(ents.get(f"{entity}/ViewContents", {}).get("ViewContents:query") or ()),
                None if axis is None else (_seconds(axis["start"]), _seconds(axis["end"])),
                tuple(
                    (r["timeline"], _seconds(r["range"]["start"]), _seconds(r["range"]["end"]))
                    for r in ranges or ()
                ),
            )
            return
        for child in ents.get(entity, {}).get("ContainerBlueprint:contents") or ():
            yield from views_of(f"/{child}", tab)

    root = first("/viewport", "ViewportBlueprint:root_container")
    container = f"/container/{uuid.UUID(bytes=bytes(root))}"
    tabs = {
        first(f"/{child}", "ContainerBlueprint:display_name", ""): f"/{child}"
        for child in ents[container]["ContainerBlueprint:contents"]
    }
    views = tuple(v for name, entity in tabs.items() for v in views_of(entity, name))
    active = f"/{first(container, 'ContainerBlueprint:active_tab', '')}"
    return Opened(
        next((name for name, entity in tabs.items() if entity == active), ""),
        first("/time_panel", "TimePanelBlueprint:timeline", ""),
        views,
        container,
        tabs,
    )


def save_variant(path: str | Path, out: str | Path, *, active_tab: str, timeline: str) -> None:
    """Save to ``out`` (a ``.rbl`` file) the blueprint the recording at ``path`` opens with,
    but opening on the tab ``active_tab`` and the timeline ``timeline``: what a user sees on
    clicking that tab and choosing that timeline. Raises ValueError for a tab it lacks."""
    path = Path(path)
    opened = opened_blueprint(path)
    if active_tab not in opened.tabs:
        raise ValueError(f"{path}'s blueprint has no tab {active_tab!r}: {', '.join(opened.tabs)}")
    reader, store = _store(path)
    # A blueprint stream, as rerun.blueprint.Blueprint.save makes one: the recording's own
    # blueprint chunks, then the new active tab and timeline on a later blueprint step.
    import rerun_bindings

    stream = rr.RecordingStream._from_native(
        rerun_bindings.new_blueprint(
            application_id=store.application_id,
            make_default=False,
            make_thread_default=False,
            default_enabled=True,
        )
    )
    stream.send_chunks(list(reader.stream(store=store)))
    stream.set_time("blueprint", sequence=1 << 40)
    stream.log(
        opened.tabs_container,
        rrba.ContainerBlueprint.from_fields(active_tab=opened.tabs[active_tab].lstrip("/")),
    )
    stream.log("time_panel", rrba.TimePanelBlueprint.from_fields(timeline=timeline))
    rerun_bindings.save_blueprint(str(out), stream.to_native())
