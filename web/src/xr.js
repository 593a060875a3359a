// immersive-ar: the twin anchored in the headset's local-floor frame, the head pose streamed at
// 10 Hz as /headset/<id>/pose (WebXR gives no eye gaze: /headset/<id>/gaze says valid: false, and
// the predictor runs without it), a goal placed with the controller ray on the floor, and the
// two-point floor calibration (stored per headset in localStorage).
import * as THREE from "three";
import { stamp } from "./twin.js";

// The head's frame (x forward, y left, z up) in a WebXR camera's axes (x right, y up, -z forward).
const HEAD_IN_CAMERA = new THREE.Quaternion().setFromRotationMatrix(
  new THREE.Matrix4().makeBasis(
    new THREE.Vector3(0, 0, -1),
    new THREE.Vector3(-1, 0, 0),
    new THREE.Vector3(0, 1, 0),
  ),
);

export function calibrationFrom(floorPoints, mapPoints) {
  // floorPoints: two THREE.Vector3 in local-floor; mapPoints: two [x, y] in map. Returns the
  // yaw about +y (rad) and the floor translation of `calib`.
  const a = mapPoints.map(([x, y]) => [x, -y]); // map -> three under mapRoot: (x, z) = (x, -y)
  const b = floorPoints.map((p) => [p.x, p.z]);
  const da = [a[1][0] - a[0][0], a[1][1] - a[0][1]];
  const db = [b[1][0] - b[0][0], b[1][1] - b[0][1]];
  const la = Math.hypot(...da), lb = Math.hypot(...db);
  if (la < 0.5 || lb < 0.5) throw new Error("calibration points must be at least 0.5 m apart");
  if (Math.abs(lb / la - 1) > 0.05) throw new Error(`points ${lb.toFixed(2)} m apart on the floor, ${la.toFixed(2)} m in the map`);
  // A rotation about +y by t takes the xz-angle atan2(z, x) to atan2(z, x) - t.
  const theta = Math.atan2(da[1], da[0]) - Math.atan2(db[1], db[0]);
  const c = Math.cos(theta), s = Math.sin(theta);
  const ra = [c * a[0][0] + s * a[0][1], -s * a[0][0] + c * a[0][1]];
  return { theta, tx: b[0][0] - ra[0], tz: b[0][1] - ra[1] };
}

export class XRClient {
  constructor({ view, twin, headset, mapPoints, log }) {
    Object.assign(this, { view, twin, headset, mapPoints, log });
    this.session = null;
    this.nextPose = 0;
    this.calibrating = null; // floor points marked so far
    this.state = window.xrdt;
    const saved = localStorage.getItem(`xrdt.calibration.${headset}`);
    if (saved) this.applyCalibration(JSON.parse(saved));
    const r = view.renderer;
    r.xr.enabled = true;
    // Both hands' target-ray spaces: whichever controller selects places the point.
    for (const i of [0, 1]) {
      const c = r.xr.getController(i);
      view.scene.add(c);
      const ray = new THREE.Line(
        new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(), new THREE.Vector3(0, 0, -5)]),
        new THREE.LineBasicMaterial({ color: 0x7bd88f }),
      );
      c.add(ray);
      c.addEventListener("select", () => this.onSelect(c));
      // The grip chooses the next strategy of the what-if list (main.js).
      c.addEventListener("squeeze", () => window.xrdtNextStrategy && window.xrdtNextStrategy());
    }
  }

  applyCalibration(c) {
    this.view.calib.rotation.set(0, c.theta, 0);
    this.view.calib.position.set(c.tx, 0, c.tz);
    this.view.calib.updateMatrixWorld(true);
    this.state.calibration = c;
  }

  async enter() {
    const session = await navigator.xr.requestSession("immersive-ar", {
      requiredFeatures: ["local-floor"],
    });
    const r = this.view.renderer;
    r.xr.setReferenceSpaceType("local-floor");
    await r.xr.setSession(session);
    this.session = session;
    this.view.scene.background = null; // see-through
    this.state.sessionStarted = true;
    session.addEventListener("end", () => {
      this.session = null;
      this.view.scene.background = this.view.background;
      this.state.sessionStarted = false;
    });
  }

  // The floor point the controller's ray hits (local-floor, y = 0), or null.
  floorHit(controller) {
    controller.updateMatrixWorld(true);
    const m = controller.matrixWorld;
    const o = new THREE.Vector3().setFromMatrixPosition(m);
    const d = new THREE.Vector3(0, 0, -1).transformDirection(m);
    if (d.y > -1e-3) return null;
    return o.clone().addScaledVector(d, -o.y / d.y);
  }

  startCalibration() {
    this.calibrating = [];
    this.log(`calibration: mark map (${this.mapPoints[0]}) then (${this.mapPoints[1]}) on the floor`);
  }

  onSelect(controller) {
    const hit = this.floorHit(controller);
    if (!hit) return;
    if (this.calibrating) {
      this.calibrating.push(hit);
      if (this.calibrating.length === 2) {
        try {
          const c = calibrationFrom(this.calibrating, this.mapPoints);
          localStorage.setItem(`xrdt.calibration.${this.headset}`, JSON.stringify(c));
          this.applyCalibration(c);
          this.log(`calibrated: yaw ${(c.theta * 180 / Math.PI).toFixed(1)}°`);
        } catch (e) {
          this.log(`calibration failed: ${e.message}`);
        }
        this.calibrating = null;
      }
      return;
    }
    const p = this.view.mapRoot.worldToLocal(hit.clone());
    this.twin.publish("/xrdt/goal", "geometry_msgs/msg/PoseStamped", {
      header: { stamp: stamp(), frame_id: "map" },
      pose: { position: { x: p.x, y: p.y, z: 0 }, orientation: { x: 0, y: 0, z: 0, w: 1 } },
    });
    this.state.goalsSent += 1;
    this.state.lastGoal = [p.x, p.y];
    this.log(`goal (${p.x.toFixed(2)}, ${p.y.toFixed(2)})`);
  }

  // Called every XR frame: the head pose in map at 10 Hz.
  frame(now, xrFrame) {
    if (!this.session || !xrFrame) return;
    this.state.xrFrames += 1;
    if (now < this.nextPose) return;
    // The viewer pose itself (three's XR camera is moved back to fit both eyes' frusta).
    const viewer = xrFrame.getViewerPose(this.view.renderer.xr.getReferenceSpace());
    if (!viewer) return;
    // On a 100 ms grid; a frame more than a slot late restarts the grid (no burst to catch up).
    this.nextPose = this.nextPose + 100 > now ? this.nextPose + 100 : now + 100;
    const tp = viewer.transform.position, to = viewer.transform.orientation;
    const pos = new THREE.Vector3(tp.x, tp.y, tp.z);
    const q = new THREE.Quaternion(to.x, to.y, to.z, to.w);
    const root = this.view.mapRoot;
    root.updateMatrixWorld(true);
    const p = root.worldToLocal(pos.clone());
    const rootQ = new THREE.Quaternion();
    root.getWorldQuaternion(rootQ);
    const head = rootQ.invert().multiply(q).multiply(HEAD_IN_CAMERA);
    const header = { stamp: stamp(), frame_id: "map" };
    const id = this.headset;
    this.twin.publish(`/headset/${id}/pose`, "geometry_msgs/msg/PoseStamped", {
      header,
      pose: { position: { x: p.x, y: p.y, z: p.z }, orientation: { x: head.x, y: head.y, z: head.z, w: head.w } },
    });
    const fwd = new THREE.Vector3(1, 0, 0).applyQuaternion(head);
    this.twin.publish(`/headset/${id}/gaze`, "xrdt_msgs/msg/EyeGaze", {
      header, origin: { x: p.x, y: p.y, z: p.z }, direction: { x: fwd.x, y: fwd.y, z: fwd.z }, valid: false,
    });
    this.state.posesSent += 1;
    this.state.lastHead = [p.x, p.y, p.z];
  }
}
