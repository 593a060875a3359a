// The xrdt web client (served by the hub at /): a desktop 3D view of the twin and, on a WebXR
// headset, an immersive-ar session. URL parameters: token (the hub token), headset (its id,
// default "web"), cal=x1,y1,x2,y2 (the map points of the calibration marks), emulate=quest3
// (install IWER, Meta's WebXR emulation runtime, for tests and development without a headset).
import * as THREE from "three";
import { SceneView } from "./scene.js";
import { Twin, fetchWorld } from "./twin.js";
import { XRClient } from "./xr.js";

const params = new URLSearchParams(location.search);
const $ = (id) => document.getElementById(id);
window.xrdt = { freeze: false, overlays: 0, overlayCount: 0, plan: null, states: 0, posesSent: 0, goalsSent: 0,
                xrFrames: 0, sessionStarted: false, errors: [], messages: [] };

function log(text) {
  window.xrdt.messages.push(text);
  const d = document.createElement("div");
  d.textContent = text;
  $("msgs").prepend(d);
}

async function main() {
  if (params.get("emulate")) {
    const { XRDevice, metaQuest3 } = await import("iwer");
    const device = new XRDevice(metaQuest3);
    device.installRuntime({ forceInstall: true });
    window.xrdtDevice = device;
  }
  const view = new SceneView($("view"));
  const twin = new Twin({ token: params.get("token"), onStatus: (s) => ($("conn").textContent = s) });
  window.xrdtRos = twin.ros; // roslibjs's Ros, for tools and tests (e.g. getTopics over rosapi)
  try {
    view.setWorld(await fetchWorld(params.get("token")));
  } catch (e) {
    log(`world: ${e.message}`);
  }
  let robot = null;
  twin.subscribe("/xrdt/state", "xrdt_msgs/msg/TwinState", (s) => {
    window.xrdt.states += 1;
    robot = s.robot;
    const held = s.watchdog.state === "hold";
    const slow = s.watchdog.state === "slow";
    $("watchdog").innerHTML = held
      ? `<span class="hold">HOLD</span>`
      : slow
        ? `<span class="hold">slow ${s.watchdog.speed_limit.toFixed(1)} m/s</span>`
        : `<span class="ok">ok</span>`;
    $("watchdog").title = s.watchdog.reasons.join("; ");
    $("tick").textContent = `${s.tick} (${s.tick_ms.toFixed(1)} ms)`;
    $("risk").textContent = s.risk.length ? Math.max(...s.risk).toFixed(3) : "–";
    $("speed").textContent = `${s.command[0].toFixed(2)} m/s`;
    const lost = (s.lost || []).length;
    $("people").textContent = `${s.people.length} people` + (lost ? `, ${lost} lost` : "");
    view.setPeople(s.people, `headset/${params.get("headset") || "web"}`);
  });
  twin.subscribe("/xrdt/overlays", "xrdt_msgs/msg/OverlayArray", (msg) => {
    window.xrdt.overlays += 1;
    if (window.xrdt.freeze) return; // a tool holds the picture still (tests' screenshots)
    window.xrdt.overlayCount = view.setOverlays(msg, robot);
    window.xrdt.overlayIds = msg.overlays.map((o) => o.id);
    const plan = msg.overlays.find((o) => o.id === "robot/plan");
    window.xrdt.plan = plan ? plan.points.map((p) => [p.x, p.y]) : null;
    const label = msg.overlays.find((o) => o.id === "status");
    if (label) $("status").textContent = label.text;
  });
  // VR-DT: the what-if strategies, ranked, each chosen by a click (or, in AR, the squeeze
  // button cycling through them); MR-DT: the decision and its reasons.
  let ranked = [];
  let chosen = null;
  const choose = (name) => {
    twin.publish("/xrdt/strategy", "xrdt_msgs/msg/StrategyChoice", { name });
    window.xrdt.strategiesChosen = (window.xrdt.strategiesChosen || 0) + 1;
    log(`strategy: ${name}`);
  };
  const showWhatIf = (res) => {
    window.xrdt.whatif = res;
    ranked = res.strategies.map((s) => s.name);
    $("whatif-info").textContent = `${res.strategies.length} × ${res.rollouts} runs of ${res.duration} s, ${(res.wall_ms / 1000).toFixed(1)} s`;
    const body = $("strategies").querySelector("tbody");
    body.innerHTML = "";
    for (const st of res.strategies) {
      const tr = document.createElement("tr");
      tr.className = "strategy" + (st.name === chosen ? " chosen" : "");
      tr.dataset.name = st.name;
      const t = st.time_to_goal;
      tr.innerHTML = `<td>${st.rank}</td><td title="${st.description}">${st.name}</td>` +
        `<td title="95% CI ${t.lo.toFixed(1)}–${t.hi.toFixed(1)}">${t.mean.toFixed(1)}±${((t.hi - t.lo) / 2).toFixed(1)}</td>` +
        `<td>${st.contact.mean.toFixed(2)}</td><td>${st.people_delay.mean.toFixed(1)}</td>`;
      tr.addEventListener("click", () => choose(st.name));
      body.appendChild(tr);
    }
  };
  twin.subscribe("/xrdt/whatif", "xrdt_msgs/msg/WhatIfResult", showWhatIf);
  twin.subscribe("/xrdt/decision", "xrdt_msgs/msg/Decision", (d) => {
    window.xrdt.decision = d;
    chosen = d.strategy;
    $("decision").textContent = `${d.auto ? "hub chose" : "chosen"}: ${d.reasons.text}`;
    for (const tr of $("strategies").querySelectorAll("tr.strategy")) {
      tr.classList.toggle("chosen", tr.dataset.name === chosen);
    }
  });
  $("ask-whatif").addEventListener("click", () => {
    $("whatif-info").textContent = "simulating…";
    twin.call("/xrdt/whatif", "xrdt_msgs/srv/WhatIf", {}).then(showWhatIf, (e) => {
      $("whatif-info").textContent = "–";
      log(`what-if: ${e}`);
    });
  });
  window.xrdtNextStrategy = () => {
    if (!ranked.length) return log("what-if: no strategies yet");
    const i = chosen === null ? 0 : (ranked.indexOf(chosen) + 1) % ranked.length;
    choose(ranked[i]);
  };
  // The hub's `status` ops without an id (roslib emits those with an id as `status:<id>`):
  // an auth failure or a refused op names why.
  twin.ros.on("status", (op) => {
    window.xrdt.errors.push(op.msg);
    log(op.msg);
  });
  const cal = (params.get("cal") || "0,0,2,0").split(",").map(Number);
  const xr = new XRClient({
    view, twin, headset: params.get("headset") || "web",
    mapPoints: [[cal[0], cal[1]], [cal[2], cal[3]]], log,
  });
  window.xrdtClient = xr;
  // For tests and tools: map points (x, y, z) to CSS pixels of the current view (the left eye's
  // camera in a session), to find an overlay in a screenshot.
  window.xrdtProject = (points) => {
    const cam = xr.session ? view.renderer.xr.getCamera().cameras[0] : view.camera;
    const el = view.renderer.domElement.getBoundingClientRect();
    view.mapRoot.updateMatrixWorld(true);
    return points.map(([x, y, z]) => {
      const v = view.mapRoot.localToWorld(new THREE.Vector3(x, y, z)).project(cam);
      return [el.left + ((v.x + 1) / 2) * el.width, el.top + ((1 - v.y) / 2) * el.height, v.z];
    });
  };
  const supported = navigator.xr && (await navigator.xr.isSessionSupported("immersive-ar"));
  $("enter-ar").disabled = !supported;
  $("enter-ar").textContent = supported ? "Enter AR" : "AR not available here";
  $("enter-ar").addEventListener("click", () => xr.enter().catch((e) => log(`AR: ${e.message}`)));
  $("calibrate").disabled = !supported;
  $("calibrate").addEventListener("click", () => xr.startCalibration());
  view.renderer.setAnimationLoop((now, xrFrame) => {
    xr.frame(now, xrFrame);
    if (!xr.session) view.controls.update();
    view.renderer.render(view.scene, view.camera);
  });
}

main().catch((e) => {
  window.xrdt.errors.push(String(e));
  log(String(e));
});
