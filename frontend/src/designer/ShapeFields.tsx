// Numeric editing of the drawn shape (the keyboard way to design: every handle has a field).
import { useEffect, useRef, useState } from "react";
import { useI18n } from "../i18n/context";
import type { MessageKey } from "../i18n";
import { NumberField, SelectField, CheckField } from "../components/forms";
import { ADL_PRESETS, type Mm, type Shape } from "../lib/shapes";
import { formatPlain, parseLocaleNumber, unitLabel } from "../lib/units";

/** A number field bound to a number: typing keeps the text, valid numbers are committed. */
export function NumInput({ label, value, onNumber, unit, min, max, digits = 0, hint, testId }: {
  label: string;
  value: number;
  onNumber: (v: number) => void;
  unit?: string | undefined;
  min?: number | undefined;
  max?: number | undefined;
  digits?: number;
  hint?: string | undefined;
  testId?: string | undefined;
}) {
  const { t, locale } = useI18n();
  const show = (v: number) => formatPlain(locale, v, digits);
  const [text, setText] = useState(() => show(value));
  const committed = useRef(value);
  useEffect(() => {
    if (Math.abs(value - committed.current) > 1e-9) {
      committed.current = value;
      setText(show(value));
    }
    // eslint-disable-next-line react-hooks/exhaustive-deps
  }, [value, locale]);
  const v = parseLocaleNumber(text);
  let error: string | undefined;
  if (!Number.isFinite(v)) error = t("form.number");
  else if ((min !== undefined && v < min) || (max !== undefined && v > max)) error = t("form.range", { min: min ?? "–", max: max ?? "–" });
  return (
    <NumberField
      label={label}
      unit={unit}
      hint={hint}
      value={text}
      error={error}
      data-testid={testId}
      onValue={(s) => {
        setText(s);
        const n = parseLocaleNumber(s);
        if (Number.isFinite(n) && (min === undefined || n >= min) && (max === undefined || n <= max)) {
          committed.current = n;
          onNumber(n);
        }
      }}
    />
  );
}

function PointInputs({ label, p, onPoint, testId }: { label: string; p: Mm; onPoint: (p: Mm) => void; testId?: string | undefined }) {
  const { t } = useI18n();
  return (
    <fieldset className="point">
      <legend>{label}</legend>
      <NumInput label={t("designer.x")} unit="mm" value={p[0]} onNumber={(x) => onPoint([x, p[1]])} min={-1500} max={1500} testId={testId ? `${testId}-x` : undefined} />
      <NumInput label={t("designer.y")} unit="mm" value={p[1]} onNumber={(y) => onPoint([p[0], y])} min={-1500} max={1500} testId={testId ? `${testId}-y` : undefined} />
    </fieldset>
  );
}

export function ShapeFields({ shape, onShape }: { shape: Shape; onShape: (s: Shape) => void }) {
  const { t, locale } = useI18n();
  const deg = unitLabel(locale, "deg");
  switch (shape.kind) {
    case "line":
      return (
        <div className="shape-fields">
          <PointInputs label={t("designer.handle_start")} p={shape.start} onPoint={(p) => onShape({ ...shape, start: p })} testId="line-start" />
          <PointInputs label={t("designer.handle_end")} p={shape.end} onPoint={(p) => onShape({ ...shape, end: p })} testId="line-end" />
        </div>
      );
    case "circle":
      return (
        <div className="shape-fields">
          <PointInputs label={t("designer.handle_centre")} p={shape.centre} onPoint={(p) => onShape({ ...shape, centre: p })} testId="centre" />
          <NumInput label={t("designer.diameter")} unit="mm" value={shape.radius * 2} min={10} max={2000} onNumber={(d) => onShape({ ...shape, radius: d / 2 })} testId="diameter" />
          <NumInput label={t("designer.start_angle")} unit={deg} value={shape.startDeg} min={-360} max={360} onNumber={(a) => onShape({ ...shape, startDeg: a })} />
          <NumInput label={t("designer.turns")} value={shape.turns} digits={1} min={0.1} max={20} onNumber={(n) => onShape({ ...shape, turns: n })} />
          <SelectField label={t("designer.direction")} value={shape.direction} onValue={(d) => onShape({ ...shape, direction: d })}
            options={[{ value: "ccw", label: t("designer.ccw") }, { value: "cw", label: t("designer.cw") }]} />
        </div>
      );
    case "arc":
      return (
        <div className="shape-fields">
          <PointInputs label={t("designer.handle_centre")} p={shape.centre} onPoint={(p) => onShape({ ...shape, centre: p })} testId="centre" />
          <NumInput label={t("designer.radius")} unit="mm" value={shape.radius} min={5} max={1000} onNumber={(r) => onShape({ ...shape, radius: r })} />
          <NumInput label={t("designer.start_angle")} unit={deg} value={shape.startDeg} min={-360} max={360} onNumber={(a) => onShape({ ...shape, startDeg: a })} />
          <NumInput label={t("designer.end_angle")} unit={deg} value={shape.endDeg} min={-360} max={360} onNumber={(a) => onShape({ ...shape, endDeg: a })} />
        </div>
      );
    case "polyline":
    case "spline":
      return (
        <div className="shape-fields">
          <p className="muted">{t("designer.points_help")}</p>
          <ol className="points">
            {shape.points.map((p, i) => (
              <li key={i}>
                <PointInputs label={t("designer.handle_point", { n: i + 1 })} p={p} onPoint={(q) => onShape({ ...shape, points: shape.points.map((x, k) => (k === i ? q : x)) })} />
              </li>
            ))}
          </ol>
          <div className="actions">
            <button type="button" className="btn" disabled={shape.points.length <= 2} onClick={() => onShape({ ...shape, points: shape.points.slice(0, -1) })}>
              {t("designer.remove_point")}
            </button>
            <button type="button" className="btn" onClick={() => {
              const last = shape.points[shape.points.length - 1] ?? [400, -300];
              onShape({ ...shape, points: [...shape.points, [last[0] + 50, last[1]]] });
            }}>
              {t("designer.add_point")}
            </button>
          </div>
          <CheckField label={t("designer.closed")} checked={shape.closed} onChecked={(c) => onShape({ ...shape, closed: c })} />
          {shape.kind === "polyline" && (
            <NumInput label={t("designer.corner_radius")} unit="mm" value={shape.cornerRadius} min={0} max={500} onNumber={(r) => onShape({ ...shape, cornerRadius: r })} />
          )}
        </div>
      );
    case "adl":
      return (
        <div className="shape-fields">
          <SelectField label={t("designer.preset")} value={shape.preset} onValue={(p) => onShape({ ...shape, preset: p })}
            options={ADL_PRESETS.map((p) => ({ value: p, label: t(`adl.${p}` as MessageKey) }))} />
          <NumInput label={t("designer.rom_fraction")} unit="%" value={shape.romFraction * 100} min={10} max={100} onNumber={(f) => onShape({ ...shape, romFraction: f / 100 })} hint={t("designer.rom_fraction_hint")} />
        </div>
      );
  }
}
