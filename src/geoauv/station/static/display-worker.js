// The station page's drawing worker: the 3-D view and the instruments (display.js).
import { handle } from "./display.js";

self.onmessage = (e) => handle(e.data, (m) => self.postMessage(m));
