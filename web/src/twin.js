// The hub connection: roslibjs (the `roslib` npm package, a stock rosbridge client) on the page's
// own origin, the token from the page's URL. Messages are the protocol's (docs/protocol.md).
import { Ros, Service, Topic } from "roslib";

export function stamp(ms = Date.now()) {
  const sec = Math.floor(ms / 1000);
  return { sec, nanosec: Math.round((ms - sec * 1000) * 1e6) };
}

export class Twin {
  constructor({ token, onStatus }) {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const url = `${scheme}://${location.host}/` + (token ? `?token=${encodeURIComponent(token)}` : "");
    this.ros = new Ros({ url });
    this.topics = {};
    this.onStatus = onStatus;
    this.ros.on("connection", () => {
      // The hub sends `status` ops (why an op was refused) only to clients that ask for them.
      this.ros.callOnConnection({ op: "set_level", level: "error" });
      onStatus("connected");
    });
    this.ros.on("close", () => onStatus("closed"));
    this.ros.on("error", () => onStatus("error"));
  }

  subscribe(name, messageType, cb, throttle = 0) {
    const t = new Topic({ ros: this.ros, name, messageType, throttle_rate: throttle, queue_length: 1 });
    t.subscribe(cb);
    return t;
  }

  publish(name, messageType, msg) {
    let t = this.topics[name];
    if (!t) {
      t = this.topics[name] = new Topic({ ros: this.ros, name, messageType });
      t.advertise();
    }
    t.publish(msg);
  }
}

// A service call as a promise (the hub answers `service_response`; a refusal rejects).
Twin.prototype.call = function (name, serviceType, request = {}) {
  const srv = new Service({ ros: this.ros, name, serviceType });
  return new Promise((resolve, reject) => srv.callService(request, resolve, reject));
};

export async function fetchWorld(token) {
  // /world needs the token as the WebSocket does.
  const r = await fetch("./world" + (token ? `?token=${encodeURIComponent(token)}` : ""));
  if (!r.ok) throw new Error(`GET /world: ${r.status}`);
  return r.json();
}
