"""FHIR R4B export of a patient's robot therapy (``fhir.resources.R4B``), and the local
CodeSystem of robot metrics.

:func:`build_bundle` makes a ``collection`` Bundle: Patient, a Device per robot used (serial,
the controller software version the robot reported in its hello, and its configuration
version; the console's own release is the Bundle's ``meta.source``), an Encounter and a
Procedure per started session, an Observation of robot metrics per analysed session
(components, local codes), range-of-motion Observations (SNOMED 364564000, bodySite +
laterality, method robot-measured, UCUM deg) per session and per robot-measured assessment,
and a QuestionnaireResponse per FMA-UE assessment.

``fhir.resources`` checks structure and types only (it accepts ``Observation(status="bogus")``,
clinical.md section 5), so :func:`check_bundle` adds our own rules: required codes, statuses
in their value sets (and final for exported results), UCUM quantities, ROM body sites and
laterality, resolvable references. :func:`validated_bundle` runs both and raises
:class:`FhirExportError` (a ValueError naming each problem) on any failure.
"""

from __future__ import annotations

import datetime as dt
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from backend.reports.definitions import (
    CODE_SYSTEM_NAME,
    CODE_SYSTEM_URL,
    CODE_SYSTEM_VERSION,
    METRIC_BY_KEY,
    METRICS,
    to_display,
)

__all__ = [
    "EXTRA_CONCEPTS",
    "FhirExportError",
    "FhirSession",
    "build_bundle",
    "check_bundle",
    "code_system",
    "validated_bundle",
]

SNOMED = "http://snomed.info/sct"
UCUM = "http://unitsofmeasure.org"
OBS_CATEGORY = "http://terminology.hl7.org/CodeSystem/observation-category"
ACT_CODE = "http://terminology.hl7.org/CodeSystem/v3-ActCode"
LATERALITY_EXT = "https://pneumarm.org/fhir/StructureDefinition/laterality"
FMA_QUESTIONNAIRE = "https://pneumarm.org/fhir/Questionnaire/fma-ue-motor"
ROM_CODE = ("364564000", "Range of joint movement (observable entity)")
JOINT_SITES = {"shoulder": ("16982005", "Shoulder joint structure"),
               "elbow": ("16953009", "Elbow joint structure")}
LATERALITY = {"left": ("7771000", "Left"), "right": ("24028007", "Right")}
PASSIVE_EXERCISE = ("183311000", "Passive exercise (regime/therapy)")
EVALUATION_PROCEDURE = ("386053000", "Evaluation procedure")
_NS = uuid.UUID("6b0f3c1e-2f4a-4c8e-9a51-7d1f0e6a2b90")

#: Concepts of the local CodeSystem besides the metrics.
EXTRA_CONCEPTS: tuple[tuple[str, str, str], ...] = (
    ("session-metrics", "Robot session metrics",
     "Panel of the robot-derived metrics of one therapy session; its components carry the "
     "metric codes of this system."),
    ("robot-measured", "Robot-measured",
     "Measured by the Pneumarm robot's joint angle sensors and analysed by the versioned "
     "analysis (method)."),
    ("mode-passive", "Robot therapy, passive mode", "The robot moves the arm along the path."),
    ("mode-active-constrained", "Robot therapy, path guidance",
     "The patient moves; the robot keeps the arm in a tunnel around the path."),
    ("mode-active-assistive", "Robot therapy, active-assistive",
     "The patient moves; the robot assists when progress stalls or lags."),
    ("mode-rom-assessment", "Robot ROM assessment",
     "The patient moves freely; the robot follows with minimal stiffness and records the "
     "range of motion reached."),
)
_LOCAL_CODES = {m.code for m in METRICS} | {c for c, _, _ in EXTRA_CONCEPTS}

ENCOUNTER_STATUS = {"planned": "planned", "running": "in-progress", "paused": "in-progress",
                    "completed": "finished", "stopped": "finished", "aborted": "finished"}
PROCEDURE_STATUS = {"running": "in-progress", "paused": "on-hold", "completed": "completed",
                    "stopped": "stopped", "aborted": "stopped"}
_VALUE_SETS = {
    "Encounter": {"planned", "arrived", "triaged", "in-progress", "onleave", "finished",
                  "cancelled", "entered-in-error", "unknown"},
    "Procedure": {"preparation", "in-progress", "not-done", "on-hold", "stopped", "completed",
                  "entered-in-error", "unknown"},
    "Observation": {"final", "preliminary", "amended", "corrected"},
    "QuestionnaireResponse": {"completed", "amended"},
}


class FhirExportError(ValueError):
    """The bundle failed fhir.resources' validation or our checks; ``problems`` lists each as
    ``"<resourceType>/<id> <field>: <why>"``."""

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        super().__init__("FHIR export refused: " + "; ".join(self.problems[:20]))


@dataclass(frozen=True, slots=True)
class FhirSession:
    """One session for the export: ``session``/``version`` rows, the exercise name, the robot
    row (or None) and the stored analysis result (or None)."""

    session: Any
    version: Any
    exercise_name: str
    robot: Any
    result: dict[str, Any] | None


def _id(kind: str, key: Any) -> str:
    return str(uuid.uuid5(_NS, f"{kind}/{key}"))


def _ref(rid: str) -> dict[str, str]:
    return {"reference": f"urn:uuid:{rid}"}


def _iso(t: dt.datetime | None) -> str | None:
    return t.astimezone(dt.UTC).isoformat().replace("+00:00", "Z") if t else None


def _cc(system: str, code: str, display: str) -> dict[str, Any]:
    return {"coding": [{"system": system, "code": code, "display": display}], "text": display}


def _local(code: str) -> dict[str, Any]:
    m = METRIC_BY_KEY.get(code.replace("-", "_"))
    display = m.display if m else next(d for c, d, _ in EXTRA_CONCEPTS if c == code)
    return {"coding": [{"system": CODE_SYSTEM_URL, "version": CODE_SYSTEM_VERSION, "code": code,
                        "display": display}], "text": display}


def _qty(value: float, unit: str, ucum: str) -> dict[str, Any]:
    return {"value": round(float(value), 6), "unit": unit, "system": UCUM, "code": ucum}


def _rom_obs(rid: str, patient_ref: dict[str, str], side: str, joint: str, lo: float, hi: float,
             when: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    code, name = JOINT_SITES[joint]
    site = _cc(SNOMED, code, name)
    if side in LATERALITY:
        lcode, lname = LATERALITY[side]
        site["extension"] = [{"url": LATERALITY_EXT, "valueCodeableConcept":
                              _cc(SNOMED, lcode, lname)}]
        site["text"] = f"{lname} {name.lower()}"
    deg = METRIC_BY_KEY[f"rom_{joint}"]
    return {
        "resourceType": "Observation", "id": rid, "status": "final",
        "category": [_cc(OBS_CATEGORY, "exam", "Exam")],
        "code": _cc(SNOMED, *ROM_CODE), "subject": patient_ref, "bodySite": site,
        "method": _local("robot-measured"),
        "valueQuantity": _qty(to_display(deg, hi - lo) or 0.0, "deg", "deg"),
        "component": [
            {"code": _local(f"rom-{joint}-min"),
             "valueQuantity": _qty(to_display(deg, lo) or 0.0, "deg", "deg")},
            {"code": _local(f"rom-{joint}-max"),
             "valueQuantity": _qty(to_display(deg, hi) or 0.0, "deg", "deg")},
        ],
        **when, **extra,
    }


#: Device.version types: the robot controller's software (as the robot reports it in its
#: hello) and the robot configuration (the one it reported, else the one the console expects)
FIRMWARE, CONFIGURATION = "firmware", "configuration"
UNREPORTED = "not reported"


def device_versions(robot: Any) -> list[dict[str, Any]]:
    """The Device.version entries of a robot: its controller software as last reported in
    its hello (``robots.reported_software_version``; "not reported" if it never linked since
    the version was recorded) and its configuration. The console's release is NOT a device
    version (it is the Bundle's ``meta.source``)."""
    fw = getattr(robot, "reported_software_version", None) or UNREPORTED
    cfg = getattr(robot, "reported_config_version", None) or robot.config_version
    return [{"type": {"text": FIRMWARE}, "value": str(fw)},
            {"type": {"text": CONFIGURATION}, "value": str(cfg)}]


def release_uri(software_version: str) -> str:
    """``urn:pneumarm:release:<version>`` of the console software that made the bundle."""
    return "urn:pneumarm:release:" + software_version.removeprefix("pneumarm ").replace(" ", "-")


def build_bundle(patient: Any, sessions: Sequence[FhirSession], assessments: Sequence[Any],
                 software_version: str, now: dt.datetime | None = None) -> dict[str, Any]:
    """The Bundle as a JSON dict (see the module doc); nothing is validated here."""
    entries: list[dict[str, Any]] = []

    def add(res: dict[str, Any]) -> dict[str, str]:
        entries.append({"fullUrl": f"urn:uuid:{res['id']}", "resource": res})
        return _ref(res["id"])

    pat = add({
        "resourceType": "Patient", "id": _id("Patient", patient.id),
        "identifier": [{"system": f"urn:pneumarm:clinic:{patient.clinic_id}:mrn",
                        "value": patient.identifier},
                       {"system": "urn:pneumarm:patient-id", "value": str(patient.id)}],
        "name": [{"family": patient.family_name, "given": [patient.given_name]}],
        "gender": patient.sex, "birthDate": patient.birth_date.isoformat(),
    })
    devices: dict[Any, dict[str, str]] = {}
    for fs in sessions:
        r = fs.robot
        if r is None or r.id in devices:
            continue
        devices[r.id] = add({
            "resourceType": "Device", "id": _id("Device", r.id), "status": "active",
            "identifier": [{"system": "urn:pneumarm:robot-id", "value": str(r.id)}],
            "manufacturer": "Pneumarm (open hardware)", "serialNumber": r.serial,
            "deviceName": [{"name": r.name or r.serial, "type": "user-friendly-name"}],
            "type": {"text": "2-DOF pneumatic-muscle upper-limb rehabilitation robot"},
            "version": device_versions(r),
        })
    for fs in sessions:
        s, v = fs.session, fs.version
        if s.started_at is None:
            continue
        period = {"start": _iso(s.started_at)}
        if s.ended_at:
            period["end"] = _iso(s.ended_at)
        enc = add({
            "resourceType": "Encounter", "id": _id("Encounter", s.id),
            "status": ENCOUNTER_STATUS.get(s.status, "unknown"),
            "class": {"system": ACT_CODE, "code": "AMB", "display": "ambulatory"},
            "type": [{"text": "Robot-assisted upper-limb therapy session"}],
            "subject": pat, "period": period,
        })
        code = (_cc(SNOMED, *PASSIVE_EXERCISE) if v.mode == "passive"
                else _local(f"mode-{v.mode}"))
        proc: dict[str, Any] = {
            "resourceType": "Procedure", "id": _id("Procedure", s.id),
            "status": PROCEDURE_STATUS.get(s.status, "unknown"), "code": code,
            "subject": pat, "encounter": enc, "performedPeriod": period,
            "note": [{"text": f"Exercise {fs.exercise_name} v{v.version}, mode {v.mode}"}],
        }
        if fs.robot is not None:
            proc["usedReference"] = [devices[fs.robot.id]]
        add(proc)
        res = fs.result
        if not res or not res.get("session"):
            continue
        values = res["session"]
        when = {"effectivePeriod": period, "encounter": enc}
        dev = {"device": devices[fs.robot.id]} if fs.robot is not None else {}
        comps = []
        for m in METRICS:
            val = values.get(m.key)
            if val is None or m.twin_only:
                continue
            comps.append({"code": _local(m.code),
                          "valueQuantity": _qty(to_display(m, val) or 0.0, m.unit, m.ucum)})
        if comps:
            add({"resourceType": "Observation", "id": _id("Obs-metrics", s.id), "status": "final",
                 "category": [_cc(OBS_CATEGORY, "therapy", "Therapy")],
                 "code": _local("session-metrics"), "subject": pat,
                 "method": _local("robot-measured"),
                 "note": [{"text": f"analysis version {res.get('analysis_version')}"}],
                 "component": comps, **when, **dev})
        for joint in ("shoulder", "elbow"):
            lo, hi = values.get(f"rom_{joint}_min"), values.get(f"rom_{joint}_max")
            if lo is not None and hi is not None:
                add(_rom_obs(_id(f"Obs-rom-{joint}", s.id), pat, patient.affected_side, joint,
                             lo, hi, when, dev))
    for a in assessments:
        at = {"effectiveDateTime": _iso(a.assessed_at)}
        if a.rom:
            for joint in ("shoulder", "elbow"):
                lo, hi = a.rom.get(f"{joint}_min"), a.rom.get(f"{joint}_max")
                if lo is not None and hi is not None:
                    add(_rom_obs(_id(f"Obs-arom-{joint}", a.id), pat, patient.affected_side,
                                 joint, lo, hi, at, {}))
        if a.fma_ue_total is not None:
            items = [{"linkId": "fma-ue-motor-total", "text": "FMA-UE motor total (0-66)",
                      "answer": [{"valueInteger": int(a.fma_ue_total)}]}]
            for k, score in sorted((a.fma_ue_items or {}).items()):
                items.append({"linkId": f"item-{k}", "answer": [{"valueInteger": int(score)}]})
            add({"resourceType": "QuestionnaireResponse", "id": _id("QR-fma", a.id),
                 "questionnaire": FMA_QUESTIONNAIRE, "status": "completed", "subject": pat,
                 "authored": _iso(a.assessed_at), "item": items})
    return {"resourceType": "Bundle", "id": _id("Bundle", f"{patient.id}/{_iso(now)}"),
            "meta": {"source": release_uri(software_version)},
            "type": "collection", "timestamp": _iso(now or dt.datetime.now(dt.UTC)),
            "entry": entries}


def _codings(cc: dict[str, Any] | None) -> list[dict[str, Any]]:
    return list((cc or {}).get("coding") or [])


def _check_quantity(where: str, q: dict[str, Any] | None, problems: list[str]) -> None:
    if q is None:
        problems.append(f"{where}: missing valueQuantity")
    elif q.get("system") != UCUM or not q.get("code"):
        problems.append(f"{where}: quantity must carry a UCUM system and code")


def _check_code(where: str, cc: dict[str, Any] | None, problems: list[str]) -> None:
    cs = _codings(cc)
    if not cs or not all(c.get("system") and c.get("code") for c in cs):
        problems.append(f"{where}: needs a coding with system and code")
    for c in cs:
        if c.get("system") == CODE_SYSTEM_URL and c.get("code") not in _LOCAL_CODES:
            problems.append(f"{where}: {c.get('code')!r} is not a code of {CODE_SYSTEM_URL}")


def check_bundle(bundle: dict[str, Any]) -> list[str]:
    """Our rules on top of fhir.resources (see the module doc); [] when the bundle passes."""
    problems: list[str] = []
    if bundle.get("type") != "collection":
        problems.append(f"Bundle.type: expected 'collection', got {bundle.get('type')!r}")
    entries = bundle.get("entry") or []
    urls = [e.get("fullUrl") for e in entries]
    if len(set(urls)) != len(urls):
        problems.append("Bundle.entry.fullUrl: duplicated")
    known = set(urls)
    for e in entries:
        r = e.get("resource") or {}
        kind, rid = r.get("resourceType"), r.get("id")
        where = f"{kind}/{rid}"
        allowed = _VALUE_SETS.get(str(kind))
        if allowed is not None and r.get("status") not in allowed:
            problems.append(f"{where} status: {r.get('status')!r} is not one of {sorted(allowed)}")
        for key in ("subject", "encounter", "device"):
            ref = (r.get(key) or {}).get("reference")
            if ref and ref not in known:
                problems.append(f"{where} {key}: reference {ref} does not resolve in the bundle")
        if kind == "Patient" and not r.get("identifier"):
            problems.append(f"{where} identifier: required")
        if kind == "Device":
            vers = {(v.get("type") or {}).get("text"): v.get("value")
                    for v in r.get("version") or []}
            if not (r.get("serialNumber") and vers.get(FIRMWARE) and vers.get(CONFIGURATION)):
                problems.append(f"{where}: serialNumber, a firmware and a configuration "
                                "version are required")
            release = ((bundle.get("meta") or {}).get("source") or "").rsplit(":", 1)[-1]
            if release and release in {str(v) for v in vers.values()}:
                problems.append(f"{where} version: the console's release {release!r} is not "
                                "the device's version")
        if kind == "Encounter" and not r.get("class"):
            problems.append(f"{where} class: required")
        if kind == "Procedure":
            _check_code(f"{where} code", r.get("code"), problems)
        if kind == "Observation":
            _check_code(f"{where} code", r.get("code"), problems)
            is_rom = any(c.get("system") == SNOMED and c.get("code") == ROM_CODE[0]
                         for c in _codings(r.get("code")))
            if is_rom:
                site = r.get("bodySite") or {}
                if not any(c.get("system") == SNOMED and c.get("code") in
                           {v[0] for v in JOINT_SITES.values()} for c in _codings(site)):
                    problems.append(f"{where} bodySite: a SNOMED shoulder or elbow joint is "
                                    "required")
                if not r.get("method"):
                    problems.append(f"{where} method: required for range of motion")
                q = r.get("valueQuantity")
                _check_quantity(f"{where} valueQuantity", q, problems)
                if q and q.get("code") != "deg":
                    problems.append(f"{where} valueQuantity: range of motion must be in UCUM deg")
            elif "component" not in r:
                _check_quantity(f"{where} valueQuantity", r.get("valueQuantity"), problems)
            for i, comp in enumerate(r.get("component") or []):
                _check_code(f"{where} component[{i}].code", comp.get("code"), problems)
                _check_quantity(f"{where} component[{i}]", comp.get("valueQuantity"), problems)
        if kind == "QuestionnaireResponse":
            if not r.get("questionnaire"):
                problems.append(f"{where} questionnaire: required")
            for it in r.get("item") or []:
                if it.get("linkId") == "fma-ue-motor-total":
                    val = ((it.get("answer") or [{}])[0]).get("valueInteger")
                    if not isinstance(val, int) or not 0 <= val <= 66:
                        problems.append(f"{where} FMA-UE total: {val!r} is not in 0..66")
    return problems


def validated_bundle(bundle: dict[str, Any]) -> dict[str, Any]:
    """``bundle`` after fhir.resources (R4B) parsing and :func:`check_bundle`, as JSON (what
    fhir.resources serialises); raises :class:`FhirExportError`."""
    from fhir.resources.R4B.bundle import Bundle
    from pydantic import ValidationError

    try:
        model = Bundle.model_validate(bundle)
    except ValidationError as exc:
        raise FhirExportError([f"{'.'.join(map(str, e['loc']))}: {e['msg']}"
                               for e in exc.errors()[:20]]) from None
    problems = check_bundle(bundle)
    if problems:
        raise FhirExportError(problems)
    out: dict[str, Any] = model.model_dump(mode="json", by_alias=True, exclude_none=True)
    return out


def code_system() -> dict[str, Any]:
    """The local CodeSystem of robot metrics (validated with fhir.resources R4B)."""
    from fhir.resources.R4B.codesystem import CodeSystem

    concepts = [{"code": m.code, "display": m.display, "definition":
                 f"{m.definition} Unit: {m.unit} (UCUM {m.ucum}); stored in {m.si_unit}."
                 + (" Digital twin only." if m.twin_only else "")} for m in METRICS]
    concepts += [{"code": c, "display": d, "definition": text} for c, d, text in EXTRA_CONCEPTS]
    cs = {
        "resourceType": "CodeSystem", "id": "pneumarm-metrics", "url": CODE_SYSTEM_URL,
        "version": CODE_SYSTEM_VERSION, "name": CODE_SYSTEM_NAME,
        "title": "Pneumarm robot metrics", "status": "active", "experimental": False,
        "publisher": "Pneumarm", "content": "complete", "caseSensitive": True,
        "description": "Robot-derived movement metrics of the Pneumarm console (definitions in "
                       "docs/reports.md), for Observation.code / component.code.",
        "count": len(concepts), "concept": concepts,
    }
    out: dict[str, Any] = CodeSystem.model_validate(cs).model_dump(
        mode="json", by_alias=True, exclude_none=True
    )
    return out
