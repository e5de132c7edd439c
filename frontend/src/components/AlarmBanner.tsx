// The alarm banner: the highest-priority unacknowledged alarm large at the top, the others
// listed under it. High = red with "!!!", medium = amber "!!", low = blue "!" (shape + word +
// colour). New high alarms are announced assertively.
import { useI18n } from "../i18n/context";
import { isMessageKey, type MessageKey } from "../i18n";
import { bannerAlarms, type Alarm } from "../lib/alarms";
import { formatTime } from "../lib/units";
import { eventText, type EventLike } from "../lib/eventText";

const ICON = { high: "!!!", medium: "!!", low: "!", info: "i" } as const;

export function alarmText(t: (k: MessageKey, v?: Record<string, string | number>) => string, a: Alarm): string {
  if (a.message) return eventText(t, { kind: a.code as EventLike["kind"], message: a.message, data: a.data ?? null });
  const key = `alarm.rules.${a.code}`;
  return isMessageKey(key) ? t(key) : t("alarm.rule", { rule: a.code });
}

export function AlarmBanner({ alarms, acknowledged, onAck }: { alarms: Alarm[]; acknowledged: ReadonlySet<string>; onAck: (id: string) => void }) {
  const { t, locale } = useI18n();
  const shown = bannerAlarms(alarms, acknowledged);
  if (shown.length === 0) return null;
  const [top, ...rest] = shown as [Alarm, ...Alarm[]];
  return (
    <section className={`alarm-banner prio-${top.priority}`} aria-label={t("alarm.banner")} data-testid="alarm-banner">
      <div className="alarm-top" role={top.priority === "high" ? "alert" : "status"}>
        <span className="alarm-icon" aria-hidden="true">{ICON[top.priority]}</span>
        <div className="alarm-body">
          <strong className="alarm-prio">{t(`prio.${top.priority}` as MessageKey)}</strong>
          <span className="alarm-msg">{alarmText(t, top)}</span>
          <span className="alarm-meta">
            {formatTime(locale, new Date(top.at).toISOString())}
            {top.id.startsWith("state:") ? ` · ${top.active ? t("alarm.active") : t("alarm.cleared")}` : ""}
          </span>
        </div>
        <button type="button" className="btn btn-ack" onClick={() => onAck(top.id)}>
          {t("alarm.ack")}
        </button>
      </div>
      {rest.length > 0 && (
        <ul className="alarm-rest">
          {rest.slice(0, 5).map((a) => (
            <li key={a.id} className={`prio-${a.priority}`}>
              <span aria-hidden="true">{ICON[a.priority]} </span>
              <strong>{t(`prio.${a.priority}` as MessageKey)}:</strong> {alarmText(t, a)}{" "}
              <button type="button" className="btn btn-small" onClick={() => onAck(a.id)}>{t("alarm.ack")}</button>
            </li>
          ))}
          {rest.length > 5 && <li>{t("alarm.more", { n: rest.length - 5 })}</li>}
        </ul>
      )}
    </section>
  );
}
