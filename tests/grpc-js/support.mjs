// What the grpc-js suite shares: the server under test, the proto contract
// loaded from proto/ as any Node.js user would load it, and the decoding of
// the google.rpc.Status a refused call carries.

import { spawn } from "node:child_process";
import { createRequire } from "node:module";
import path from "node:path";
import { fileURLToPath } from "node:url";

import grpc from "@grpc/grpc-js";
import protoLoader from "@grpc/proto-loader";
import protobuf from "protobufjs";

const require = createRequire(import.meta.url);
const here = path.dirname(fileURLToPath(import.meta.url));
const repo = path.resolve(here, "../..");

const LOADER = { keepCase: true, longs: String, enums: String, defaults: true, oneofs: true };

export const skyhold = grpc.loadPackageDefinition(
  protoLoader.loadSync("skyhold/v1/control_service.proto", {
    ...LOADER,
    includeDirs: [path.join(repo, "proto")],
  }),
).skyhold.v1;

const healthProtos = path.join(path.dirname(require.resolve("grpc-health-check/package.json")), "proto");
export const health = grpc.loadPackageDefinition(
  protoLoader.loadSync("health/v1/health.proto", { ...LOADER, includeDirs: [healthProtos] }),
).grpc.health.v1;

const googleProtos = path.dirname(require.resolve("google-proto-files/package.json"));
const rpc = protobuf.loadSync([
  path.join(googleProtos, "google/rpc/status.proto"),
  path.join(googleProtos, "google/rpc/error_details.proto"),
]);
const Status = rpc.lookupType("google.rpc.Status");
const BadRequest = rpc.lookupType("google.rpc.BadRequest");

/** The fields a refused call's `google.rpc.BadRequest` names. */
export function violatedFields(error) {
  const [details] = error.metadata.get("grpc-status-details-bin");
  if (!details) return [];
  const status = Status.decode(details);
  return status.details
    .filter((any) => any.type_url === "type.googleapis.com/google.rpc.BadRequest")
    .flatMap((any) => BadRequest.decode(any.value).fieldViolations.map((v) => v.field));
}

/**
 * `skyhold serve` on 127.0.0.1 and a port of its choosing, sessions in
 * memory; the binary is $SKYHOLD_BIN, else the release build. Resolves to
 * { address, stop } once the server prints its listening line.
 */
export function startServer(args = []) {
  const binary = process.env.SKYHOLD_BIN ?? path.join(repo, "target/release/skyhold");
  const serve = ["serve", "--addr", "127.0.0.1:0", "--state-dir", "", "--log-level", "warn"];
  const child = spawn(binary, [...serve, ...args], {
    stdio: ["ignore", "pipe", "inherit"],
  });
  return new Promise((resolve, reject) => {
    let out = "";
    child.on("error", reject);
    child.on("exit", (code) => reject(new Error(`skyhold serve exited (${code}) before listening`)));
    child.stdout.on("data", (chunk) => {
      out += chunk;
      const found = /skyhold listening on (\S+)/.exec(out);
      if (found) {
        child.removeAllListeners("exit");
        const stop = () =>
          new Promise((done) => {
            child.on("exit", done);
            child.kill("SIGTERM");
          });
        resolve({ address: found[1], stop });
      }
    });
  });
}

/** Calls a unary method as a promise: resolves to the response, rejects with the ServiceError. */
export function call(client, method, request, options = {}) {
  return new Promise((resolve, reject) => {
    client[method](request, new grpc.Metadata(), { deadline: Date.now() + 10_000, ...options }, (error, response) =>
      error ? reject(error) : resolve(response),
    );
  });
}

/** Inputs of a short manoeuvre: a step to 10 deg of bank with a small gyro signal. */
export function scriptedInputs(n) {
  const deg = Math.PI / 180;
  return Array.from({ length: n }, (_, k) => ({
    dt: 0.01,
    attitude: { roll: 0.5 * deg * Math.sin(0.3 * k), pitch: 0.02, yaw: 0.0 },
    reference: { roll: 10 * deg, pitch: 0.03, yaw: 0.0 },
    gyro: { p: 0.01 * Math.cos(0.2 * k), q: 0.002, r: -0.001 },
    airspeed: 25.0,
  }));
}

export function stepRequest(sessionId, sequence, input) {
  return { session_id: sessionId, sequence, ...input };
}

/** A response without the one value that is not reproducible: the controller's time. */
export function comparable(step) {
  const { compute_time_ns, durable_sequence, ...rest } = step;
  return rest;
}
