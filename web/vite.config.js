// Built by `make web` into the Python package, where the hub serves it (`xrdt serve`, GET /).
import { defineConfig } from "vite";

export default defineConfig({
  base: "./",
  build: {
    outDir: "../src/xrdt/twin/web",
    emptyOutDir: true,
    chunkSizeWarningLimit: 2000,
  },
});
