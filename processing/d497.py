"""ASABE D497's speed term of a tillage tool's draught, one per implement type.

D497 gives a tool's draught per unit width and depth as F_i (A + B S + C S^2)
W T, S in km/h. Only the speed factor g(S) = A + B S + C S^2 matters to tlog:
a draught at speed S is brought to another speed S' by g(S') / g(S). The
configured implement's ``type`` picks the row (``[implement] type``):

- ``narrow``: narrow-point sub-soiler, A = 226, B = 0, C = 1.8;
- ``winged``: winged-point sub-soiler, A = 294, B = 0, C = 2.4.

Every speed correction in tlog (the maps' index, its exponent fit, the
advice's draught at another speed) takes the term from here. The simulator
has its own (``fieldsim.specs``) and never reads this one."""

from __future__ import annotations

from dataclasses import dataclass

from processing._num import Num


@dataclass(frozen=True)
class SpeedTerm:
    """ASABE D497's speed factor A + B S + C S^2 (S in km/h); defaults: narrow-point sub-soiler."""

    a: float = 226.0
    b: float = 0.0
    c: float = 1.8
    kind: str = "narrow"

    def factor(self, speed_km_h: Num) -> Num:
        """g(S), in D497's units (N per tool per cm of depth)."""
        return self.a + self.b * speed_km_h + self.c * speed_km_h * speed_km_h

    def describe(self) -> str:
        return (
            f"ASABE D497 speed factor A + B*S + C*S^2 (S km/h) of a {self.kind}-point sub-soiler, "
            f"A={self.a:g}, B={self.b:g}, C={self.c:g}"
        )


#: D497's rows by implement type (``[implement] type``)
SPEED_TERMS: dict[str, SpeedTerm] = {
    "narrow": SpeedTerm(226.0, 0.0, 1.8, "narrow"),
    "winged": SpeedTerm(294.0, 0.0, 2.4, "winged"),
}
IMPLEMENT_TYPES: tuple[str, ...] = tuple(SPEED_TERMS)


def speed_term(implement_type: str) -> SpeedTerm:
    """The D497 speed term of an implement type; ValueError for an unknown one."""
    try:
        return SPEED_TERMS[implement_type]
    except KeyError:
        raise ValueError(f"unknown implement type {implement_type!r} (one of {', '.join(SPEED_TERMS)})") from None
