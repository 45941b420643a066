// Pan and zoom of the dashboard's drawings (no framework): every <div data-zoom> holding an
// <svg> gets drag-to-pan, wheel zoom about the pointer, and +, - and reset buttons, all by
// rewriting the SVG's viewBox. A drag does not follow the link it started on.
"use strict";

(function () {
  function parseBox(svg) {
    return svg.getAttribute("viewBox").split(/[\s,]+/).map(Number);
  }

  function setBox(svg, box) {
    svg.setAttribute("viewBox", box.map(function (v) { return v.toFixed(1); }).join(" "));
  }

  // The SVG point under a client position.
  function svgPoint(svg, box, clientX, clientY) {
    var rect = svg.getBoundingClientRect();
    var scale = Math.max(box[2] / rect.width, box[3] / rect.height);
    var offsetX = (rect.width * scale - box[2]) / 2;
    var offsetY = (rect.height * scale - box[3]) / 2;
    return [box[0] - offsetX + (clientX - rect.left) * scale,
            box[1] - offsetY + (clientY - rect.top) * scale, scale];
  }

  function zoomAbout(svg, factor, clientX, clientY) {
    var box = parseBox(svg);
    var at = clientX === undefined
      ? [box[0] + box[2] / 2, box[1] + box[3] / 2]
      : svgPoint(svg, box, clientX, clientY);
    var w = box[2] / factor, h = box[3] / factor;
    setBox(svg, [at[0] - (at[0] - box[0]) / factor, at[1] - (at[1] - box[1]) / factor, w, h]);
  }

  function button(label, title, onClick) {
    var b = document.createElement("button");
    b.type = "button";
    b.textContent = label;
    b.title = title;
    b.addEventListener("click", onClick);
    return b;
  }

  function attach(holder) {
    var svg = holder.querySelector("svg");
    if (!svg || !svg.getAttribute("viewBox")) { return; }
    var initial = svg.getAttribute("viewBox");
    var drag = null;
    var moved = false;

    var buttons = document.createElement("div");
    buttons.className = "zoom-buttons";
    buttons.appendChild(button("+", "zoom in", function () { zoomAbout(svg, 1.5); }));
    buttons.appendChild(button("\u2212", "zoom out", function () { zoomAbout(svg, 1 / 1.5); }));
    buttons.appendChild(button("\u21ba", "show all", function () { svg.setAttribute("viewBox", initial); }));
    holder.appendChild(buttons);

    svg.addEventListener("wheel", function (e) {
      e.preventDefault();
      zoomAbout(svg, e.deltaY < 0 ? 1.2 : 1 / 1.2, e.clientX, e.clientY);
    }, { passive: false });

    svg.addEventListener("pointerdown", function (e) {
      if (e.button !== 0) { return; }
      drag = { x: e.clientX, y: e.clientY, box: parseBox(svg) };
      moved = false;
    });
    svg.addEventListener("pointermove", function (e) {
      if (!drag) { return; }
      var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
      if (!moved && Math.abs(dx) + Math.abs(dy) < 4) { return; }
      if (!moved) { svg.setPointerCapture(e.pointerId); }
      moved = true;
      svg.classList.add("dragging");
      var scale = svgPoint(svg, drag.box, 0, 0)[2];
      setBox(svg, [drag.box[0] - dx * scale, drag.box[1] - dy * scale, drag.box[2], drag.box[3]]);
    });
    function end() {
      drag = null;
      svg.classList.remove("dragging");
    }
    svg.addEventListener("pointerup", end);
    svg.addEventListener("pointercancel", end);
    // a drag that ends on a room is not a click on it
    svg.addEventListener("click", function (e) {
      if (moved) { e.preventDefault(); e.stopPropagation(); moved = false; }
    }, true);
  }

  function start() {
    Array.prototype.forEach.call(document.querySelectorAll("[data-zoom]"), attach);
  }
  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", start);
  } else {
    start();
  }
})();
