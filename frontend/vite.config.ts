import { defineConfig } from "vitest/config";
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
  test: { environment: "jsdom" },
});
