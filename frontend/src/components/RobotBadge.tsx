import { useI18n } from "../i18n/context";
import type { LiveStatus } from "../lib/live";
import type { MessageKey } from "../i18n";

/** A robot's status as a word plus a shape (never colour alone). */
export function StatusBadge({ status }: { status: LiveStatus }) {
  const { t } = useI18n();
  const icon: Record<LiveStatus, string> = {
    offline: "○",
    idle: "●",
    armed: "◆",
    running: "▶",
    paused: "❚❚",
    stopped: "■",
    fault: "▲",
    unknown: "?",
  };
  return (
    <span className={`badge badge-${status}`} data-testid="robot-status">
      <span aria-hidden="true">{icon[status]}</span> {t(`robot.status.${status}` as MessageKey)}
    </span>
  );
}

export function SessionBadge({ status }: { status: string }) {
  const { t } = useI18n();
  return <span className={`badge badge-session-${status}`}>{t(`session.status.${status}` as MessageKey)}</span>;
}
