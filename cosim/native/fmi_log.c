/* An FMI 2 logger that formats its message with the variadic arguments (which ctypes
 * callbacks cannot receive) and hands the text to one sink, with the component environment
 * the FMU passes back: the Python side tells the plants apart by it (cosim/fmi_log.py). */
#include <stdarg.h>
#include <stdio.h>

typedef void (*rc_log_sink)(void *environment, const char *instance, int status, const char *category,
                            const char *message);

static rc_log_sink sink = NULL;

void rc_set_log_sink(rc_log_sink s) { sink = s; }

void rc_log(void *environment, const char *instance, int status, const char *category, const char *message, ...) {
    char text[4096];
    va_list arguments;
    va_start(arguments, message);
    vsnprintf(text, sizeof text, message ? message : "", arguments);
    va_end(arguments);
    if (sink) sink(environment, instance, status, category, text);
}
