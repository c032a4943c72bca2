"""The heads-up display: device health, key channels, loop stats, REC and take name.

:func:`hud_lines` turns the latest tick (plus loop stats and recording state)
into coloured text lines — pure Python, tested without GL. :func:`rasterize`
draws them with Pillow's built-in bitmap font into a premultiplied RGBA array
the renderer blends over the frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from puppet.sink import Event, Tick
from puppet.types import Health

RGB = tuple[int, int, int]
WHITE: RGB = (230, 232, 235)
DIM: RGB = (140, 144, 150)
RED: RGB = (240, 60, 60)
HEALTH_COLOR: dict[Health, RGB] = {
    Health.OK: (90, 220, 110),
    Health.STALE: (235, 200, 70),
    Health.OFFLINE: (150, 150, 150),
    Health.FAULT: (240, 70, 70),
}
START_KINDS = ("record_start", "record.start", "rec_start")
STOP_KINDS = ("record_stop", "record.stop", "rec_stop")
MAX_CHANNELS = 8


@dataclass
class RecordState:
    """Whether a take is being recorded, and its name; fed by record events."""

    recording: bool = False
    take: str = ""

    def feed(self, events: Iterable[Event]) -> None:
        for e in events:
            if e.kind in START_KINDS:
                self.recording = True
                self.take = str(e.data.get("take") or e.data.get("name") or self.take)
            elif e.kind in STOP_KINDS:
                self.recording = False


def hud_lines(
    tick: Tick | None,
    channel_names: Sequence[str],
    key_channels: Sequence[str],
    loop: Mapping[str, float] | None,
    record: RecordState,
    extra: Sequence[str] = (),
) -> list[tuple[str, RGB]]:
    """The HUD's text, top to bottom, each line with its colour."""
    lines: list[tuple[str, RGB]] = []
    if record.recording:
        lines.append((f"(*) REC  {record.take}".rstrip(), RED))
    elif record.take:
        lines.append((f"take {record.take} (stopped)", DIM))
    if tick is None:
        lines.append(("waiting for the loop...", DIM))
        return lines + [(e, DIM) for e in extra]
    for d in tick.devices:
        detail = f"  {d.detail}" if d.detail and d.health is not Health.OK else ""
        lines.append(
            (
                f"{d.name:<12} {d.health.value:<7} {d.rate_hz:7.1f} Hz{detail}",
                HEALTH_COLOR[d.health],
            )
        )
    if loop:
        lines.append(
            (
                f"loop {loop.get('achieved_hz', 0.0):.1f} Hz  late p99 "
                f"{loop.get('lateness_us_p99', 0.0):.0f} us  tick p50 "
                f"{loop.get('tick_us_p50', 0.0):.0f} us  overruns {int(loop.get('overruns', 0))}",
                WHITE,
            )
        )
    names = list(key_channels) or list(channel_names[:MAX_CHANNELS])
    index = {n: i for i, n in enumerate(channel_names)}
    width = max((len(n) for n in names[:MAX_CHANNELS]), default=0) + 1
    for name in names[:MAX_CHANNELS]:
        i = index.get(name)
        if i is None or i >= len(tick.channels):
            lines.append((f"{name:<{width}} -", DIM))
            continue
        value = float(tick.channels[i])
        fresh = bool(tick.fresh[i]) if i < len(tick.fresh) else False
        text = "nan" if math.isnan(value) else f"{value:+9.3f}"
        lines.append(
            (f"{name:<{width}} {text}{'' if fresh else '  stale'}", WHITE if fresh else DIM)
        )
    return lines + [(e, DIM) for e in extra]


_FONT: Any = None


def _font() -> Any:
    global _FONT
    if _FONT is None:
        from PIL import ImageFont

        # A monospace face keeps the columns aligned; Pillow's own font is the fallback.
        try:
            _FONT = ImageFont.truetype("DejaVuSansMono.ttf", 13)
        except OSError:
            try:
                _FONT = ImageFont.load_default(size=13)
            except TypeError:  # Pillow < 10.1: the fixed bitmap font only
                _FONT = ImageFont.load_default()
    return _FONT


def rasterize(
    lines: Sequence[tuple[str, RGB]], padding: int = 6, line_height: int = 17
) -> np.ndarray:
    """Text lines → premultiplied RGBA ``(h, w, 4)`` uint8 on a translucent panel."""
    from PIL import Image, ImageDraw

    font = _font()
    width = max((int(font.getlength(t)) for t, _ in lines), default=0) + 2 * padding
    height = len(lines) * line_height + 2 * padding
    img = Image.new("RGBA", (max(width, 1), max(height, 1)), (0, 0, 0, 150))
    draw = ImageDraw.Draw(img)
    for k, (text, color) in enumerate(lines):
        draw.text((padding, padding + k * line_height), text, font=font, fill=(*color, 255))
    rgba = np.asarray(img, dtype=np.float32)
    rgba[..., :3] *= rgba[..., 3:4] / 255.0  # premultiply for ONE, ONE_MINUS_SRC_ALPHA
    return rgba.astype(np.uint8)


StatsFn = Callable[[], Mapping[str, float]]
