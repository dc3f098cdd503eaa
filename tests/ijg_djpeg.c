/* Decode one baseline JPEG with IJG libjpeg's defaults (islow IDCT, fancy upsampling) and write
   it to standard output as a binary PPM (RGB). Test-only reference: the decoder VPR-Bench's
   OpenCV used; built by tests/ijg_jpeg.py from the copy of IJG libjpeg 9 in OpenCV's sources. */
#include <stdio.h>
#include <stdlib.h>
#include "jpeglib.h"

int main(int argc, char **argv) {
  struct jpeg_decompress_struct cinfo;
  struct jpeg_error_mgr jerr;
  FILE *in;
  JSAMPROW row;
  if (argc != 2 || !(in = fopen(argv[1], "rb"))) {
    fprintf(stderr, "usage: ijg_djpeg FILE.jpg > FILE.ppm\n");
    return 2;
  }
  cinfo.err = jpeg_std_error(&jerr); /* a corrupt file exits with libjpeg's own message */
  jpeg_create_decompress(&cinfo);
  jpeg_stdio_src(&cinfo, in);
  jpeg_read_header(&cinfo, TRUE);
  cinfo.out_color_space = JCS_RGB;
  jpeg_start_decompress(&cinfo);
  printf("P6\n%u %u\n255\n", cinfo.output_width, cinfo.output_height);
  row = malloc((size_t)cinfo.output_width * cinfo.output_components);
  while (cinfo.output_scanline < cinfo.output_height) {
    jpeg_read_scanlines(&cinfo, &row, 1);
    fwrite(row, 1, (size_t)cinfo.output_width * cinfo.output_components, stdout);
  }
  jpeg_finish_decompress(&cinfo);
  jpeg_destroy_decompress(&cinfo);
  free(row);
  fclose(in);
  return 0;
}
