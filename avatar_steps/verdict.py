"""The input check's findings: a reason per finding and the verdict they give."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

VERDICTS = ("good", "doubtful", "unusable")


@dataclass
class Reason:
    """One finding: ``code`` (stable, for scripts), ``severity`` (unusable | doubtful | note: a note
    leaves the verdict as it is), a one-line
    ``message``, the ``view`` it concerns (or None), the measured ``value`` and its ``threshold``,
    and further numbers in ``details``."""

    code: str
    severity: str
    message: str
    view: str | None = None
    value: float | None = None
    threshold: float | None = None
    details: dict = field(default_factory=dict)


@dataclass
class CheckResult:
    verdict: str
    reasons: list
    views: dict  # view id -> its numbers
    summary: dict  # set-wide numbers

    def codes(self) -> list:
        return [r.code for r in self.reasons]

    def reason(self, code: str):
        """The first reason with this code, or None."""
        return next((r for r in self.reasons if r.code == code), None)

    def to_json(self) -> dict:
        return {
            "verdict": self.verdict,
            "reasons": [asdict(r) for r in self.reasons],
            "summary": self.summary,
            "views": self.views,
        }

    def lines(self) -> list:
        out = [f"verdict: {self.verdict}"]
        for r in self.reasons:
            out.append(f"{r.severity}: {r.code}" + (f" [{r.view}]" if r.view else "") + f": {r.message}")
        return out


# ---------------------------------------------------------------- the criteria
def reason(code, severity, message, view=None, value=None, threshold=None, **details) -> Reason:
    return Reason(
        code,
        severity,
        message,
        view,
        None if value is None else float(value),
        None if threshold is None else float(threshold),
        details,
    )
