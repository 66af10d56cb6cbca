"""A campaign's folder: one record per finished trial, written atomically, so that a campaign
stopped anywhere (Ctrl-C, a killed worker or process) resumes with exactly the trials missing;
the tables and pictures are made from the records.

::

    DIR/campaign_spec.json    the spec (and its fingerprint): a resume must be the same campaign
    DIR/records/trial_NNNN.json   one finished trial each
    DIR/trials.parquet        every record, one row per trial (made at the end)
    DIR/campaign.json         success rates with Wilson 95 % intervals
    DIR/report.html           the pictures and tables
    DIR/failures/trial_NNNN.toml  each failed trial as a plain scenario (``uamkit run`` / ``plan``)
    DIR/out_of_reach/trial_NNNN_draw_K.toml  each instance drawn again (its goal out of reach)
"""

from __future__ import annotations

import io
import json
import math
import textwrap
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import tomli_w

from uamkit.campaign.spec import CampaignSpec
from uamkit.campaign.trial import instance_scenario
from uamkit.io import write_bytes_atomic, write_json_atomic, write_text_atomic
from uamkit.pipeline import OutputError, prepare_out


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


class CampaignStore:
    """The records of one campaign in ``out``."""

    def __init__(self, out: str | Path, spec: CampaignSpec):
        self.out = prepare_out(out)
        self.spec = spec
        self.records = self.out / "records"
        self.records.mkdir(exist_ok=True)
        meta = self.out / "campaign_spec.json"
        mine = {"fingerprint": spec.fingerprint, "spec": spec.doc}
        if meta.is_file():
            theirs = json.loads(meta.read_text())
            if theirs.get("fingerprint") != spec.fingerprint:
                raise OutputError(
                    f"--out {self.out}: holds another campaign (spec {theirs.get('fingerprint')}, "
                    f"this one {spec.fingerprint}); resume it with its own spec or use another folder"
                )
        else:
            write_json_atomic(meta, mine)

    def path(self, trial: int) -> Path:
        return self.records / f"trial_{trial:04d}.json"

    def done(self) -> set[int]:
        """Trials with a complete record (a half-written file never has the final name)."""
        out = set()
        for p in self.records.glob("trial_*.json"):
            try:
                out.add(int(json.loads(p.read_text())["trial"]))
            except (ValueError, KeyError, json.JSONDecodeError):
                p.unlink()  # cannot happen with atomic writes; a damaged file is redone
        return out

    def missing(self) -> list[int]:
        done = self.done()
        return [t for t in range(self.spec.trials) if t not in done]

    def write(self, row: dict[str, Any]) -> None:
        write_json_atomic(self.path(int(row["trial"])), {k: _clean(v) for k, v in row.items()})

    def rows(self) -> list[dict[str, Any]]:
        """The records of trials 0..trials-1, in order (every key of every record)."""
        rows = [
            json.loads(self.path(t).read_text())
            for t in sorted(self.done())
            if t < self.spec.trials
        ]
        keys = sorted({k for r in rows for k in r}, key=_column_order)
        return [{k: r.get(k) for k in keys} for r in rows]

    def write_parquet(self, rows: list[dict[str, Any]]) -> Path:
        table = pa.Table.from_pylist(rows)
        buf = io.BytesIO()
        pq.write_table(table, buf)
        return write_bytes_atomic(self.out / "trials.parquet", buf.getvalue())

    def write_failures(self, rows: list[dict[str, Any]]) -> list[Path]:
        """Each failed trial as a plain scenario file that reproduces it."""
        command = "uamkit run" if self.spec.mode == "fly" else "uamkit plan"
        out = []
        for r in rows:
            if r["success"] or r["noise_seed"] is None:  # no instance was drawn: nothing to rerun
                continue
            why = r["plan_failure"] or r["flight_failure"] or "error"
            skip = int(r.get("out_of_reach") or 0)
            out.append(self._scenario_file("failures", int(r["trial"]), skip, why, command))
        return out

    def write_out_of_reach(self, rows: list[dict[str, Any]]) -> list[Path]:
        """Each instance drawn again because its goal was out of reach, as a scenario file
        (``uamkit plan`` shows the failure)."""
        out = []
        for r in rows:
            reasons = (r.get("out_of_reach_why") or "").split(" | ")
            for k in range(int(r.get("out_of_reach") or 0)):
                why = f"out of reach: {reasons[k] if k < len(reasons) else ''}"
                out.append(
                    self._scenario_file("out_of_reach", int(r["trial"]), k, why, "uamkit plan", k)
                )
        return out

    def _scenario_file(
        self,
        folder_name: str,
        trial: int,
        skip: int,
        why: str,
        command: str,
        draw: int | None = None,
    ) -> Path:
        folder = self.out / folder_name
        folder.mkdir(exist_ok=True)
        inst, conditions, seed = self.spec.instance(trial, skip)
        raw = instance_scenario(inst, conditions, seed)
        stem = f"trial_{trial:04d}" + ("" if draw is None else f"_draw_{draw}")
        raw["name"] = f"{self.spec.name}_{stem}"
        which = f"trial {trial}" + ("" if draw is None else f", instance {draw + 1} drawn for it")
        lines = textwrap.wrap(f"{which} of campaign '{self.spec.name}' ({why}); reproduce it:", 96)
        head = "".join(f"# {line}\n" for line in lines)
        head += f"#   {command} {folder.name}/{stem}.toml --out DIR\n"
        path = folder / f"{stem}.toml"
        write_text_atomic(path, head + tomli_w.dumps(raw))
        return path


def _column_order(key: str) -> tuple[int, str]:
    if key == "trial":
        return (0, key)
    if key.startswith("p:"):
        return (2, key)
    if key.startswith("c:"):
        return (3, key)
    return (1, key)
