import { defineConfig } from "vitest/config";

// Vitest 5's reporter calls Map.groupBy (Node >= 21); the Makefile promises Node >= 20.
const mapWithGroupBy = Map as unknown as { groupBy?: unknown };
if (typeof mapWithGroupBy.groupBy !== "function") {
  mapWithGroupBy.groupBy = <K, V>(items: Iterable<V>, key: (v: V, i: number) => K): Map<K, V[]> => {
    const out = new Map<K, V[]>();
    let i = 0;
    for (const v of items) {
      const k = key(v, i++);
      const list = out.get(k);
      if (list) list.push(v);
      else out.set(k, [v]);
    }
    return out;
  };
}
import react from "@vitejs/plugin-react";

// The console server serves the built files at "/" (backend serves frontend/dist).
// In development, `npm run dev` proxies the API and WebSockets to a local server.
export default defineConfig({
  plugins: [react()],
  build: { outDir: "dist", sourcemap: false, chunkSizeWarningLimit: 600 },
  server: {
    proxy: {
      "/api": { target: "http://127.0.0.1:8000", ws: true },
      "/robots": { target: "http://127.0.0.1:8000", ws: true },
    },
  },
  test: { environment: "jsdom", setupFiles: ["src/test/setup.ts"] },
});
