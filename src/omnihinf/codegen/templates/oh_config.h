/* @STAMP@ */
/* omnihinf core: this export's build configuration (generated). */
#ifndef OMNIHINF_OH_CONFIG_H
#define OMNIHINF_OH_CONFIG_H
@if float32@

/* generated with --float32 */
#define OMNIHINF_FLOAT32
@end@
@if no_discrete@

/* generated with --design continuous */
#define OMNIHINF_NO_DISCRETE
@end@

/* the core's external names carry the prefix "@prefix@" (several exports link into one
 * program) */
@for name in core_symbols@
#define @name@ @prefix@_@name@
@end@
#endif
