// /docs and /redoc: start Swagger UI or ReDoc on this server's OpenAPI document (files under /static/vendor/).
"use strict";
(() => {
  const swagger = document.getElementById("swagger-ui"), redoc = document.getElementById("redoc");
  if (swagger) {
    window.ui = SwaggerUIBundle({
      url: swagger.dataset.openapi, dom_id: "#swagger-ui", deepLinking: true, layout: "BaseLayout",
      presets: [SwaggerUIBundle.presets.apis], showExtensions: true, showCommonExtensions: true,
    });
  }
  if (redoc) Redoc.init(redoc.dataset.openapi, { hideDownloadButton: false }, redoc);
})();
