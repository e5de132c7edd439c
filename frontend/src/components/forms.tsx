// Labelled, keyboard-accessible form controls; a server error for a field is shown under it
// (aria-invalid + aria-describedby), problems without a field in an alert above the form.
import { useId, type ReactNode, type SelectHTMLAttributes, type InputHTMLAttributes, type TextareaHTMLAttributes } from "react";
import { ApiError } from "../api/problem";
import { useI18n } from "../i18n/context";
import { isMessageKey } from "../i18n";

interface FieldProps {
  label: string;
  /** Shown under the label (units, ranges). */
  hint?: string | undefined;
  /** The error for this field (client check or the server's message). */
  error?: string | undefined;
  children: (ids: { id: string; describedBy: string | undefined; invalid: boolean }) => ReactNode;
  className?: string | undefined;
}

export function Field({ label, hint, error, children, className }: FieldProps) {
  const id = useId();
  const hintId = hint ? `${id}-hint` : "";
  const errId = error ? `${id}-err` : "";
  const describedBy = [hintId, errId].filter(Boolean).join(" ") || undefined;
  return (
    <div className={`field${error ? " field-invalid" : ""}${className ? ` ${className}` : ""}`}>
      <label htmlFor={id}>{label}</label>
      {hint && (
        <span className="hint" id={hintId}>
          {hint}
        </span>
      )}
      {children({ id, describedBy, invalid: Boolean(error) })}
      {error && (
        <span className="field-error" id={errId} role="alert">
          {error}
        </span>
      )}
    </div>
  );
}

type InputProps = Omit<InputHTMLAttributes<HTMLInputElement>, "onChange" | "value"> & {
  label: string;
  hint?: string | undefined;
  error?: string | undefined;
  value: string;
  onValue: (v: string) => void;
};

export function TextField({ label, hint, error, value, onValue, className, ...rest }: InputProps) {
  return (
    <Field label={label} hint={hint} error={error} className={className}>
      {({ id, describedBy, invalid }) => (
        <input
          id={id}
          type="text"
          value={value}
          aria-describedby={describedBy}
          aria-invalid={invalid || undefined}
          onChange={(e) => onValue(e.target.value)}
          {...rest}
        />
      )}
    </Field>
  );
}

/** A number typed as text (either decimal separator), with its unit after the box. */
export function NumberField({ unit, ...props }: InputProps & { unit?: string | undefined }) {
  const { label, hint, error, value, onValue, className, ...rest } = props;
  return (
    <Field label={label} hint={hint} error={error} className={className}>
      {({ id, describedBy, invalid }) => (
        <span className="with-unit">
          <input
            id={id}
            type="text"
            inputMode="decimal"
            autoComplete="off"
            value={value}
            aria-describedby={describedBy}
            aria-invalid={invalid || undefined}
            onChange={(e) => onValue(e.target.value)}
            {...rest}
          />
          {unit && <span className="unit" aria-hidden="true">{unit}</span>}
        </span>
      )}
    </Field>
  );
}

type TextAreaProps = Omit<TextareaHTMLAttributes<HTMLTextAreaElement>, "onChange" | "value"> & {
  label: string;
  hint?: string;
  error?: string | undefined;
  value: string;
  onValue: (v: string) => void;
};

export function TextArea({ label, hint, error, value, onValue, ...rest }: TextAreaProps) {
  return (
    <Field label={label} hint={hint} error={error}>
      {({ id, describedBy, invalid }) => (
        <textarea
          id={id}
          value={value}
          aria-describedby={describedBy}
          aria-invalid={invalid || undefined}
          onChange={(e) => onValue(e.target.value)}
          rows={3}
          {...rest}
        />
      )}
    </Field>
  );
}

type SelectProps<V extends string> = Omit<SelectHTMLAttributes<HTMLSelectElement>, "onChange" | "value"> & {
  label: string;
  hint?: string | undefined;
  error?: string | undefined;
  value: V;
  options: ReadonlyArray<{ value: V; label: string }>;
  onValue: (v: V) => void;
};

export function SelectField<V extends string>({ label, hint, error, value, options, onValue, ...rest }: SelectProps<V>) {
  return (
    <Field label={label} hint={hint} error={error}>
      {({ id, describedBy, invalid }) => (
        <select
          id={id}
          value={value}
          aria-describedby={describedBy}
          aria-invalid={invalid || undefined}
          onChange={(e) => onValue(e.target.value as V)}
          {...rest}
        >
          {options.map((o) => (
            <option key={o.value} value={o.value}>
              {o.label}
            </option>
          ))}
        </select>
      )}
    </Field>
  );
}

export function CheckField({ label, checked, onChecked, error, hint, disabled }: {
  label: string;
  checked: boolean;
  onChecked: (v: boolean) => void;
  error?: string | undefined;
  hint?: string;
  disabled?: boolean;
}) {
  const id = useId();
  const errId = error ? `${id}-err` : undefined;
  return (
    <div className={`check${error ? " field-invalid" : ""}`}>
      <input
        id={id}
        type="checkbox"
        checked={checked}
        disabled={disabled}
        aria-invalid={error ? true : undefined}
        aria-describedby={errId}
        onChange={(e) => onChecked(e.target.checked)}
      />
      <label htmlFor={id}>
        {label}
        {hint && <span className="hint"> {hint}</span>}
      </label>
      {error && (
        <span className="field-error" id={errId} role="alert">
          {error}
        </span>
      )}
    </div>
  );
}

/** The problem of a failed call, in words: network, login, permissions, conflicts; the
 * server's detail and every field message the form could not place. */
export function ProblemAlert({ error, placed = [] }: { error: unknown; placed?: readonly string[] }) {
  const { t } = useI18n();
  if (!error) return null;
  let title = t("error.generic");
  const lines: string[] = [];
  if (error instanceof ApiError) {
    const key = `error.http.${error.status}`;
    title = isMessageKey(key) ? t(key) : t("error.generic");
    const detail = error.detail;
    if (detail) lines.push(detail);
    const rest = error.unplaced(placed).filter((m) => m !== detail);
    lines.push(...rest);
    if (error.problem.request_id && error.status >= 500) lines.push(t("error.request_id", { id: error.problem.request_id }));
  } else if (error instanceof Error) {
    lines.push(error.message);
  }
  return (
    <div className="alert alert-error" role="alert">
      <strong>{title}</strong>
      {lines.length > 0 && (
        <ul>
          {lines.map((l, i) => (
            <li key={i}>{l}</li>
          ))}
        </ul>
      )}
    </div>
  );
}
