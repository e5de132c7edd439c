// The robot's 3D view (issue 6): viser's page through the console's authenticated proxy.
import { useI18n } from "../i18n/context";

export function viewerUrl(robotId: string): string {
  return `/api/v1/robots/${encodeURIComponent(robotId)}/viewer/`;
}

export function ViewerFrame({ robotId, title, height = 360 }: { robotId: string | null; title: string; height?: number }) {
  const { t } = useI18n();
  if (!robotId) {
    return (
      <div className="viewer-placeholder" style={{ height }} role="note">
        {t("viewer.choose_robot")}
      </div>
    );
  }
  return <iframe className="viewer" src={viewerUrl(robotId)} title={title} style={{ height }} loading="lazy" data-testid="viewer-frame" />;
}
