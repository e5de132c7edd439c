// The robot's 3D view (issue 6): viser's page through the console's authenticated proxy.
// It can be switched off (remembered on this computer): on a PC without a graphics card the
// 3D page renders in software and takes CPU from everything else.
import { useState } from "react";
import { useI18n } from "../i18n/context";
import { CheckField } from "./forms";

const PREF = "pneumarm.viewer3d";

export function viewerUrl(robotId: string): string {
  return `/api/v1/robots/${encodeURIComponent(robotId)}/viewer/`;
}

function readPref(): boolean {
  try {
    return window.localStorage.getItem(PREF) !== "off";
  } catch {
    return true;
  }
}

export function ViewerFrame({ robotId, title, height = 360 }: { robotId: string | null; title: string; height?: number }) {
  const { t } = useI18n();
  const [on, setOn] = useState(readPref);
  const toggle = (v: boolean) => {
    setOn(v);
    try {
      window.localStorage.setItem(PREF, v ? "on" : "off");
    } catch {
      /* not remembered */
    }
  };
  return (
    <div className="viewer-box">
      <CheckField label={t("viewer.show")} checked={on} onChecked={toggle} />
      {!robotId ? (
        <div className="viewer-placeholder" style={{ height }} role="note">
          {t("viewer.choose_robot")}
        </div>
      ) : on ? (
        <iframe className="viewer" src={viewerUrl(robotId)} title={title} style={{ height }} loading="lazy" data-testid="viewer-frame" />
      ) : (
        <div className="viewer-placeholder" style={{ height: Math.min(height, 120) }} role="note">
          {t("viewer.off")}
        </div>
      )}
    </div>
  );
}
