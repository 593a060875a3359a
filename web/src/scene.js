// The 3D twin: three.js is y-up, the twin's map frame is z-up (x forward, y left), so everything
// of the map lives under `mapRoot`, rotated -90° about x (map (x, y, z) -> three (x, z, -y)).
// In AR, `calib` (a yaw and a floor translation) places the map in the headset's local-floor.
import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
import { Line2 } from "three/examples/jsm/lines/Line2.js";
import { LineGeometry } from "three/examples/jsm/lines/LineGeometry.js";
import { LineMaterial } from "three/examples/jsm/lines/LineMaterial.js";

// The protocol's colours are sRGB (as Foxglove and Unity read them); three.js works in linear.
const rgb = (c) => new THREE.Color().setRGB(c.r, c.g, c.b, THREE.SRGBColorSpace);

export class SceneView {
  constructor(el) {
    this.renderer = new THREE.WebGLRenderer({ antialias: true, alpha: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio);
    this.renderer.setSize(el.clientWidth, el.clientHeight);
    el.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.background = new THREE.Color(0x1b1d22);
    this.scene.background = this.background;
    this.camera = new THREE.PerspectiveCamera(50, el.clientWidth / el.clientHeight, 0.05, 200);
    this.camera.position.set(6, 14, 9);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.target.set(6, 0, 0);
    this.controls.update();
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 2.0));
    const sun = new THREE.DirectionalLight(0xffffff, 1.5);
    sun.position.set(5, 10, 4);
    this.scene.add(sun);
    this.calib = new THREE.Group();
    this.scene.add(this.calib);
    this.mapRoot = new THREE.Group();
    this.mapRoot.rotation.x = -Math.PI / 2;
    this.calib.add(this.mapRoot);
    const grid = new THREE.GridHelper(40, 40, 0x444a55, 0x30343c);
    grid.rotation.x = Math.PI / 2; // in the map's xy plane
    this.mapRoot.add(grid);
    this.overlays = new Map(); // id -> Object3D
    this.lineMaterials = [];
    window.addEventListener("resize", () => this.resize(el));
  }

  resize(el) {
    this.camera.aspect = el.clientWidth / el.clientHeight;
    this.camera.updateProjectionMatrix();
    this.renderer.setSize(el.clientWidth, el.clientHeight);
    for (const m of this.lineMaterials) m.resolution.set(el.clientWidth, el.clientHeight);
  }

  setWorld(world) {
    const mat = new THREE.MeshStandardMaterial({ color: 0x8a8f9c, transparent: true, opacity: 0.85 });
    for (const poly of world.polygons) {
      const shape = new THREE.Shape(poly.map(([x, y]) => new THREE.Vector2(x, y)));
      const geo = new THREE.ExtrudeGeometry(shape, { depth: 1.0, bevelEnabled: false });
      this.mapRoot.add(new THREE.Mesh(geo, mat));
    }
    if (world.bounds) {
      const [x0, y0, x1, y1] = world.bounds;
      this.controls.target.set((x0 + x1) / 2, 0, -(y0 + y1) / 2);
      const span = Math.max(x1 - x0, y1 - y0);
      this.camera.position.set((x0 + x1) / 2 - 0.1 * span, 0.3 * span + 3, -(y0 + y1) / 2 + 0.3 * span);
      this.controls.update();
    }
  }

  line(points, color, width, z = 0.03) {
    const pos = [];
    for (const p of points) pos.push(p.x, p.y, (p.z || 0) + z);
    const geo = new LineGeometry();
    geo.setPositions(pos);
    const mat = new LineMaterial({ color: rgb(color), linewidth: width, transparent: color.a < 1, opacity: color.a });
    mat.resolution.set(this.renderer.domElement.width, this.renderer.domElement.height);
    this.lineMaterials.push(mat);
    return new Line2(geo, mat);
  }

  label(text) {
    const long = text.length > 14; // the decision's sentence, not a one-word status
    const c = document.createElement("canvas");
    c.width = long ? 768 : 256;
    c.height = 64;
    const g = c.getContext("2d");
    g.fillStyle = "rgba(20,22,28,0.75)";
    g.fillRect(0, 0, c.width, 64);
    g.fillStyle = text === "HOLD" ? "#ff6b6b" : "#ffffff";
    g.font = long ? "bold 30px sans-serif" : "bold 34px sans-serif";
    g.textAlign = "center";
    g.fillText(text, c.width / 2, 44);
    const s = new THREE.Sprite(new THREE.SpriteMaterial({ map: new THREE.CanvasTexture(c) }));
    s.scale.set(long ? 4.8 : 1.6, 0.4, 1);
    return s;
  }

  // Replace the overlays with those of one /xrdt/overlays message; returns how many were drawn.
  setOverlays(msg, robot) {
    for (const obj of this.overlays.values()) {
      this.mapRoot.remove(obj);
      obj.traverse((o) => o.geometry && o.geometry.dispose());
    }
    this.overlays.clear();
    this.lineMaterials = [];
    for (const ov of msg.overlays) {
      let obj = null;
      if (ov.kind === "path" && ov.points.length > 1) {
        const plan = ov.id === "robot/plan";
        obj = this.line(ov.points, ov.color, plan ? 6 : 3, plan ? 0.06 : 0.04);
      } else if (ov.kind === "box" && ov.points.length) {
        const geo = new THREE.BoxGeometry(ov.size.x, ov.size.y, ov.size.z || 0.4);
        // See-through, so that the plan under it and the floor stay visible (in AR, the real robot).
        const mat = new THREE.MeshBasicMaterial({ color: rgb(ov.color), transparent: true, opacity: 0.5, depthWrite: false });
        obj = new THREE.Mesh(geo, mat);
        obj.position.set(ov.points[0].x, ov.points[0].y, (ov.size.z || 0.4) / 2);
        obj.rotation.z = ov.angle;
      } else if (ov.kind === "ellipse" && ov.points.length) {
        const curve = new THREE.EllipseCurve(0, 0, ov.size.x / 2, ov.size.y / 2, 0, 2 * Math.PI, false, ov.angle);
        const pts = curve.getPoints(32).map((p) => ({ x: p.x + ov.points[0].x, y: p.y + ov.points[0].y }));
        obj = this.line(pts, ov.color, 2, 0.05);
      } else if (ov.kind === "label") {
        // At its point (the decision's, at the predicted crossing), else above the robot.
        obj = this.label(ov.text);
        const at = ov.points.length ? ov.points[0] : robot || { x: 0, y: 0 };
        obj.position.set(at.x, at.y, ov.points.length ? at.z || 1.2 : 1.2);
      }
      if (obj) {
        obj.name = ov.id;
        this.mapRoot.add(obj);
        this.overlays.set(ov.id, obj);
      }
    }
    return this.overlays.size;
  }

  setPeople(people, self = null) {
    if (!this.peopleGroup) {
      this.peopleGroup = new THREE.Group();
      this.mapRoot.add(this.peopleGroup);
    }
    this.peopleGroup.clear();
    const mat = new THREE.MeshStandardMaterial({ color: 0xff8c1a });
    for (const p of people) {
      if (self && p.source === self) continue; // the wearer of this headset
      const m = new THREE.Mesh(new THREE.CylinderGeometry(0.25, 0.25, 1.7, 16), mat);
      m.rotation.x = Math.PI / 2; // the cylinder's axis along map z
      m.position.set(p.x, p.y, 0.85);
      this.peopleGroup.add(m);
    }
  }
}
