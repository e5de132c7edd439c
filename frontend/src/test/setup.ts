// Vitest setup: unmount what a test rendered (testing-library's auto-cleanup needs globals).
import { cleanup } from "@testing-library/react";
import { afterEach } from "vitest";

afterEach(() => cleanup());
