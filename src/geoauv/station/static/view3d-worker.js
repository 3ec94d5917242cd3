// The station page's 3-D view in a Web Worker (view3d.js: the protocol and the drawing).
import { handle } from "./view3d.js";

self.onmessage = (e) => handle(e.data, (m) => self.postMessage(m));
