// Search from disk: a stand-in for `Worker` on file:// pages, where Chromium refuses to start a web worker.
//
// Material's search runs its index in a worker (assets/javascripts/workers/search.*.js) and, on file://, reads
// the index from search/search_index.js, which the offline plugin writes. This file runs the worker's script
// in a hidden about:blank iframe of the same page instead: messages to the "worker" are dispatched as
// `message` events in the iframe, and the script's `postMessage` calls come back as `message` events on the
// stand-in. `importScripts` loads scripts one after another (the search script awaits it).
//
// The offline plugin adds a polyfill from a CDN unless one whose path contains "iframe-worker" is configured;
// this file is that polyfill (mkdocs.yml: extra.polyfills), so the site loads nothing from another host.
(function () {
  "use strict";
  if (location.protocol !== "file:" || typeof document === "undefined") return;

  function loadScript(frameDocument, url) {
    return new Promise(function (resolve, reject) {
      var script = frameDocument.createElement("script");
      script.src = url;
      script.onload = function () { resolve(); };
      script.onerror = function () { reject(new Error("cannot load " + url)); };
      frameDocument.body.appendChild(script);
    });
  }

  class FileWorker extends EventTarget {
    constructor(url) {
      super();
      this.onmessage = null;
      this.onerror = null;
      var stand = this;
      var frame = document.createElement("iframe");
      frame.hidden = true;
      frame.setAttribute("aria-hidden", "true");
      document.body.appendChild(frame);
      this.frame = frame;
      var scope = frame.contentWindow;
      var frameDocument = scope.document;
      frameDocument.open();
      frameDocument.write("<!doctype html><html><head></head><body></body></html>");
      frameDocument.close();
      // what the worker's script sees as its global functions
      scope.postMessage = function (data) {
        setTimeout(function () { stand.deliver(data); }, 0);
      };
      scope.importScripts = function () {
        var urls = Array.prototype.slice.call(arguments);
        return urls.reduce(function (done, next) {
          return done.then(function () { return loadScript(frameDocument, new URL(next, url).href); });
        }, Promise.resolve());
      };
      this.started = loadScript(frameDocument, new URL(url, document.baseURI).href).catch(function (error) {
        var event = new ErrorEvent("error", { message: String(error) });
        if (typeof stand.onerror === "function") stand.onerror(event);
        stand.dispatchEvent(event);
        throw error;
      });
      this.scope = scope;
    }

    deliver(data) {
      var event = new MessageEvent("message", { data: data });
      if (typeof this.onmessage === "function") this.onmessage(event);
      this.dispatchEvent(event);
    }

    postMessage(data) {
      var scope = this.scope;
      this.started.then(function () {
        scope.dispatchEvent(new scope.MessageEvent("message", { data: data }));
      });
    }

    terminate() {
      if (this.frame.parentNode) this.frame.parentNode.removeChild(this.frame);
    }
  }

  // Material's worker script detects an iframe host by this name on its parent (for the lunr language files)
  window.IFrameWorker = FileWorker;
  window.Worker = FileWorker;
})();
