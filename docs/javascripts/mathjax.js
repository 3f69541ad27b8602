// MathJax for pymdownx.arithmatex (generic mode), as the Material for MkDocs docs configure it. mkdocs.yml loads
// this configuration, then the vendored MathJax 3.2.2 bundle javascripts/mathjax/tex-svg.js (from `npm pack
// mathjax@3.2.2`, es5/tex-svg.js; Apache-2.0, LICENSE beside it): TeX input and SVG output with the fonts
// inside, so nothing is fetched from another host and the formulas render offline.
window.MathJax = {
  tex: {inlineMath: [["\\(", "\\)"]], displayMath: [["\\[", "\\]"]], processEscapes: true, processEnvironments: true},
  options: {ignoreHtmlClass: ".*|", processHtmlClass: "arithmatex"},
};
// On every page (MathJax typesets the first one itself when it starts): once MathJax has started, forget the
// previous page's formulas and typeset this one. The SVG output's cache is clearFontCache (clearCache is CHTML's).
document$.subscribe(() => {
  MathJax.startup.promise.then(() => {
    MathJax.startup.output.clearFontCache();
    MathJax.typesetClear();
    MathJax.texReset();
    return MathJax.typesetPromise();
  });
});
