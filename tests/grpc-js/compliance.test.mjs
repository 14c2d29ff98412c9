// skyhold's proto contract from Node.js with @grpc/grpc-js: a gRPC stack
// of its own (its own HTTP/2, flow control, keepalive and compression),
// beside the Rust (tonic) and Python (grpcio) suites. Run by `make
// node-test`, against a real server on a loopback port.

import assert from "node:assert/strict";
import { after, before, test } from "node:test";
import { setTimeout as sleep } from "node:timers/promises";

import grpc from "@grpc/grpc-js";

import {
  call,
  comparable,
  health,
  scriptedInputs,
  skyhold,
  startServer,
  stepRequest,
  violatedFields,
} from "./support.mjs";

const insecure = grpc.credentials.createInsecure();
let server;
let client;

before(async () => {
  server = await startServer();
  client = new skyhold.ControlService(server.address, insecure);
});

after(async () => {
  client?.close();
  await server?.stop();
});

async function create(kind = "CONTROLLER_KIND_COMPOSITE", on = client) {
  const { session } = await call(on, "CreateSession", { kind, preset: "default" });
  return session.session_id;
}

/** Steps `inputs` on one stream, every request written before any answer is read. */
function streamSteps(sessionId, inputs, on = client) {
  return new Promise((resolve, reject) => {
    const answers = [];
    const stream = on.StepStream(new grpc.Metadata(), { deadline: Date.now() + 20_000 });
    stream.on("data", (answer) => answers.push(answer));
    stream.on("error", reject);
    stream.on("end", () => resolve(answers));
    inputs.forEach((input, k) => stream.write({ step: stepRequest(sessionId, k + 1, input) }));
    stream.end();
  });
}

test("health answers SERVING for the server and for ControlService, and NOT_FOUND for another", async () => {
  const checker = new health.Health(server.address, insecure);
  try {
    for (const service of ["", "skyhold.v1.ControlService"]) {
      const { status } = await call(checker, "Check", { service });
      assert.equal(status, "SERVING", service);
    }
    await assert.rejects(call(checker, "Check", { service: "no.such.Service" }), {
      code: grpc.status.NOT_FOUND,
    });
  } finally {
    checker.close();
  }
});

test("unary, stream and batch steps of twin sessions give the same bits", async () => {
  const inputs = scriptedInputs(40);
  const [unary, streamed, batched] = [await create(), await create(), await create()];
  const byUnary = [];
  for (const [k, input] of inputs.entries()) {
    byUnary.push(await call(client, "Step", stepRequest(unary, k + 1, input)));
  }
  const byStream = await streamSteps(streamed, inputs);
  const byBatch = [];
  for (const [k, input] of inputs.entries()) {
    const { results } = await call(client, "StepBatch", { steps: [stepRequest(batched, k + 1, input)] });
    byBatch.push(results[0].step);
  }
  assert.equal(byStream.length, inputs.length);
  for (const [k, answer] of byUnary.entries()) {
    assert.equal(byStream[k].result, "step", `stream answer ${k + 1}`);
    const [a, s, b] = [answer, byStream[k].step, byBatch[k]].map((r) => ({
      ...comparable(r),
      session_id: "",
    }));
    assert.equal(s.sequence, String(k + 1), "the stream answers in order");
    assert.deepEqual(s, a, `step ${k + 1}: stream against unary`);
    assert.deepEqual(b, a, `step ${k + 1}: batch against unary`);
    for (const surface of ["aileron", "elevator", "rudder"]) {
      assert.ok(Number.isFinite(answer.command[surface]), `step ${k + 1} ${surface}`);
    }
  }
});

test("a bad step is INVALID_ARGUMENT naming its field, and the session is as it was", async () => {
  const [victim, twin] = [await create(), await create()];
  const inputs = scriptedInputs(4);
  for (const id of [victim, twin]) {
    for (const [k, input] of inputs.slice(0, 3).entries()) await call(client, "Step", stepRequest(id, k + 1, input));
  }
  const cases = [
    [{ attitude: { ...inputs[3].attitude, roll: Number.NaN } }, "attitude.roll"],
    [{ gyro: { ...inputs[3].gyro, q: Number.POSITIVE_INFINITY } }, "gyro.q"],
    [{ dt: 0 }, "dt"],
    [{ dt: -0.01 }, "dt"],
  ];
  for (const [change, field] of cases) {
    const error = await call(client, "Step", stepRequest(victim, 4, { ...inputs[3], ...change })).then(
      () => assert.fail(`${field}: accepted`),
      (e) => e,
    );
    assert.equal(error.code, grpc.status.INVALID_ARGUMENT, field);
    assert.ok(violatedFields(error).includes(field), `${field} not in ${violatedFields(error)}: ${error.details}`);
    const { session } = await call(client, "GetSession", { session_id: victim });
    assert.equal(session.step_count, "3", `${field} stepped the session`);
  }
  const after = await call(client, "Step", stepRequest(victim, 4, inputs[3]));
  const reference = await call(client, "Step", stepRequest(twin, 4, inputs[3]));
  assert.deepEqual({ ...comparable(after), session_id: "" }, { ...comparable(reference), session_id: "" });
});

test("a resent sequence answers the cached response; unknown sessions and old sequences are refused", async () => {
  const id = await create();
  const [input] = scriptedInputs(1);
  const first = await call(client, "Step", stepRequest(id, 1, input));
  const again = await call(client, "Step", stepRequest(id, 1, input));
  assert.deepEqual(again, first, "the same response, its compute time included");
  await call(client, "Step", stepRequest(id, 5, input));
  await assert.rejects(call(client, "Step", stepRequest(id, 3, input)), { code: grpc.status.FAILED_PRECONDITION });
  await assert.rejects(call(client, "Step", stepRequest("no-such-session", 1, input)), { code: grpc.status.NOT_FOUND });
  await assert.rejects(call(client, "Step", stepRequest(id, 0, input)), (error) => {
    assert.equal(error.code, grpc.status.INVALID_ARGUMENT);
    assert.ok(violatedFields(error).includes("sequence"), violatedFields(error).join());
    return true;
  });
});

test("a bad stream item answers its error in place and the stream goes on", async () => {
  const id = await create();
  const inputs = scriptedInputs(3);
  inputs[1] = { ...inputs[1], dt: Number.NaN };
  const answers = await streamSteps(id, inputs);
  assert.deepEqual(
    answers.map((a) => a.result),
    ["step", "error", "step"],
  );
  assert.equal(answers[1].error.code, grpc.status.INVALID_ARGUMENT);
  assert.ok(answers[1].error.field_violations.some((v) => v.field === "dt"));
  assert.equal(answers[2].step.step_index, "2", "only accepted steps count");
});

test("requests compressed with gzip are answered", async () => {
  const gzip = new skyhold.ControlService(server.address, insecure, {
    "grpc.default_compression_algorithm": 2,
  });
  try {
    const [plain, compressed] = [await create(), await create("CONTROLLER_KIND_COMPOSITE", gzip)];
    const inputs = scriptedInputs(5);
    const expected = (await streamSteps(plain, inputs)).map((a) => ({ ...comparable(a.step), session_id: "" }));
    const answers = await streamSteps(compressed, inputs, gzip);
    assert.deepEqual(
      answers.map((a) => ({ ...comparable(a.step), session_id: "" })),
      expected,
      "the same answers as without compression",
    );
  } finally {
    gzip.close();
  }
});

test("keepalive pings every second keep the connection open and usable", async () => {
  const pinging = new skyhold.ControlService(server.address, insecure, {
    "grpc.keepalive_time_ms": 1000,
    "grpc.keepalive_timeout_ms": 2000,
    "grpc.keepalive_permit_without_calls": 1,
  });
  try {
    const id = await create("CONTROLLER_KIND_COMPOSITE", pinging);
    const channel = pinging.getChannel();
    assert.equal(channel.getConnectivityState(false), grpc.connectivityState.READY);
    await sleep(3500);
    assert.equal(channel.getConnectivityState(false), grpc.connectivityState.READY, "the connection was closed");
    const [input] = scriptedInputs(1);
    const answer = await call(pinging, "Step", stepRequest(id, 1, input));
    assert.equal(answer.step_index, "1");
  } finally {
    pinging.close();
  }
});

test("a stream cancelled mid-way leaves its session and the server serving", async () => {
  const id = await create();
  const inputs = scriptedInputs(3);
  await new Promise((resolve) => {
    const stream = client.StepStream();
    stream.on("data", () => stream.cancel());
    stream.on("error", (error) => {
      assert.equal(error.code, grpc.status.CANCELLED);
      resolve();
    });
    stream.write({ step: stepRequest(id, 1, inputs[0]) });
  });
  const next = await call(client, "Step", stepRequest(id, 2, inputs[1]));
  assert.equal(next.step_index, "2");
});

test("malformed session ids are refused on their field", async () => {
  for (const id of ["a b", "ü".repeat(4), "x".repeat(300)]) {
    await assert.rejects(call(client, "CreateSession", { session_id: id, kind: "CONTROLLER_KIND_CASCADE" }), (error) => {
      assert.equal(error.code, grpc.status.INVALID_ARGUMENT, id);
      assert.ok(violatedFields(error).includes("session_id"), `${id}: ${violatedFields(error)}`);
      return true;
    });
  }
});
