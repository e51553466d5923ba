/* The book's interactive 3-D figures (book/_ext/figure3d.py writes them): each
   <figure class="figure3d"> holds its plotly figure as JSON; this draws it with plotly.js
   (served from _static, like everything the book loads) and adds the frames of its slider.
   Until it is drawn, and where no script runs or the page is printed, the static image shows. */
(function () {
  "use strict";

  function draw(figure) {
    const spec = JSON.parse(figure.querySelector("script.figure3d-spec").textContent);
    const plot = figure.querySelector(".figure3d-plot");
    figure.classList.add("figure3d-js"); // shows the plot box, hides the static image
    return Plotly.newPlot(plot, spec.data, spec.layout, spec.config)
      .then((gd) => (spec.frames.length ? Plotly.addFrames(gd, spec.frames) : null))
      .then(() => figure.classList.add("figure3d-drawn"))
      .catch((error) => {
        figure.classList.remove("figure3d-js"); // the static image again
        console.error(`figure ${figure.id} could not be drawn: ${error}`);
      });
  }

  function start() {
    const figures = document.querySelectorAll("figure.figure3d");
    if (!window.Plotly) {
      if (figures.length) console.error("plotly.js is not loaded: the figures stay static");
      return;
    }
    figures.forEach(draw);
  }

  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", start);
  } else {
    start();
  }
})();
